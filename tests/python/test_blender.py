"""The Blender add-on (tools/blender/surge_bake.py) in a headless Blender: a tiny bake made with
the surge binary is loaded as particles and as a surface, and tests/blender/check_addon.py checks
inside Blender that each frame shows that frame's data. Blender comes from the system (Debian's
`blender` package, which scripts/test installs); BLENDER names another binary."""

import os
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def blender():
    exe = os.environ.get("BLENDER") or shutil.which("blender")
    assert exe, "blender not found: install it (apt-get install blender) or set BLENDER"
    return exe


def test_addon_follows_the_timeline(tmp_path):
    bake = tmp_path / "bake"
    subprocess.run(
        [os.environ["SURGE_BIN"], "run", str(ROOT / "tests/data/usd_export.toml"), "--out", str(bake),
         "--backend", "cpu", "--mesh", "--quiet"],
        check=True,
    )
    scripts = tmp_path / "blender-scripts"
    scripts.mkdir()
    # The add-on is installed into a scripts folder of the test's own, not the user's.
    env = dict(os.environ, BLENDER_USER_SCRIPTS=str(scripts))
    run = subprocess.run(
        [blender(), "-b", "--factory-startup", "--python", str(ROOT / "tests/blender/check_addon.py"),
         "--", str(bake)],
        env=env, capture_output=True, text=True, timeout=600,
    )
    out = run.stdout + run.stderr
    assert run.returncode == 0 and "check_addon: ok" in out, out
    assert "particles of 4 frames match" in out and "surface meshes of 4 frames match" in out, out
    assert (scripts / "addons" / "surge_bake.py").is_file()
