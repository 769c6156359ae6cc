//! The compiled pipelines of a device, shared by every simulation on it.
//!
//! Compiling Surge's shaders is the slow part of creating a simulation (hundreds of milliseconds
//! on a GPU driver, seconds on a software one), and nothing in a pipeline depends on the scene:
//! the grid, the kernel, the transfer and the solver are uniform values, the scan levels and the
//! fault hook are the only pipeline-overridable constants and each has a fixed set of values.
//! So [`Pipelines`] holds one set per device: the step's passes compiled at creation, the
//! optional passes (viscosity, volume correction, emitters, obstacles, the ghost-fluid surface,
//! the surface reconstruction) compiled the first time a scene needs them and kept for the next, a cache keyed
//! by the pass set ([`crate::limits::PassSet`]). A simulation's settings live in its own buffers
//! (the pressure solve's method and tolerance in its [`PressurePass`]'s uniform), so simulations
//! with different scenes share one set safely.

use std::sync::{Arc, OnceLock};

use crate::GpuError;
use crate::kernel::ComputeKernel;
use crate::limits::{self, PassSet};
use crate::passes::advect::AdvectPass;
use crate::passes::bin::BinPass;
use crate::passes::boundary::BoundaryPass;
use crate::passes::classify::ClassifyPass;
use crate::passes::divergence::DivergencePass;
use crate::passes::emit::EmitKernels;
use crate::passes::extrapolate::ExtrapolatePass;
use crate::passes::g2p::G2pPass;
use crate::passes::ghost::GhostPass;
use crate::passes::gravity::GravityPass;
use crate::passes::max_speed::MaxSpeedPass;
use crate::passes::p2g::P2gPass;
use crate::passes::pressure::{PressureKernels, PressurePass};
use crate::passes::project::ProjectPass;
use crate::passes::reorder::ReorderPass;
use crate::passes::solid::{SolidGridPass, SolidPass};
use crate::passes::tension::TensionPass;
use crate::passes::viscosity::ViscosityPass;
use crate::passes::volume::VolumeKernels;
use crate::surface::SurfacePipelines;

/// Every pipeline of the step on one device, and the optional passes once a scene has needed them.
/// Create it once per device with [`Self::new`] and hand it to any number of simulations
/// ([`crate::GpuSimulation::with_pipelines`]); [`crate::GpuSimulation::new`] makes a set of its
/// own, which [`crate::GpuSimulation::pipelines`] gives out for the next simulation.
#[derive(Debug)]
pub struct Pipelines {
    device: wgpu::Device,
    pub(crate) advect: AdvectPass,
    pub(crate) bin: BinPass,
    pub(crate) reorder: ReorderPass,
    pub(crate) p2g: P2gPass,
    pub(crate) classify: ClassifyPass,
    pub(crate) gravity: GravityPass,
    pub(crate) boundary: BoundaryPass,
    pub(crate) divergence: DivergencePass,
    pressure: Arc<PressureKernels>,
    pub(crate) project: ProjectPass,
    pub(crate) extrapolate: ExtrapolatePass,
    pub(crate) g2p: G2pPass,
    pub(crate) max_speed: MaxSpeedPass,
    viscosity: OnceLock<Arc<ViscosityPass>>,
    volume: OnceLock<Arc<VolumeKernels>>,
    emit: OnceLock<Arc<EmitKernels>>,
    obstacles: OnceLock<(Arc<SolidPass>, Arc<SolidGridPass>)>,
    surface: OnceLock<Arc<SurfacePipelines>>,
    ghost: OnceLock<Arc<GhostPass>>,
    tension: OnceLock<Arc<TensionPass>>,
    g2p_fault: OnceLock<Arc<ComputeKernel>>,
}

impl Pipelines {
    /// Compiles the step's passes on `device`, after checking that it has the limits they need
    /// ([`GpuError::Limit`] naming the first one short, see [`crate::required_limits`]); a shader
    /// or pipeline the driver refuses is a [`GpuError::Validation`].
    pub fn new(device: &wgpu::Device) -> Result<Arc<Self>, GpuError> {
        limits::check_set(device, PassSet::Step)?;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let pipelines = Self {
            device: device.clone(),
            advect: AdvectPass::new(device),
            bin: BinPass::new(device),
            reorder: ReorderPass::new(device),
            p2g: P2gPass::new(device),
            classify: ClassifyPass::new(device),
            gravity: GravityPass::new(device),
            boundary: BoundaryPass::new(device),
            divergence: DivergencePass::new(device),
            pressure: Arc::new(PressureKernels::new(device)),
            project: ProjectPass::new(device),
            extrapolate: ExtrapolatePass::new(device),
            g2p: G2pPass::new(device),
            max_speed: MaxSpeedPass::new(device),
            viscosity: OnceLock::new(),
            volume: OnceLock::new(),
            emit: OnceLock::new(),
            obstacles: OnceLock::new(),
            surface: OnceLock::new(),
            ghost: OnceLock::new(),
            tension: OnceLock::new(),
            g2p_fault: OnceLock::new(),
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Validation(e.to_string()));
        }
        Ok(Arc::new(pipelines))
    }

    /// The device the pipelines were compiled on.
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// `Err(GpuError::OtherDevice)` unless these pipelines were compiled on `device`.
    pub(crate) fn check_device(&self, device: &wgpu::Device) -> Result<(), GpuError> {
        if self.device == *device {
            Ok(())
        } else {
            Err(GpuError::OtherDevice)
        }
    }

    /// The pass sets compiled so far, the step first.
    pub fn compiled(&self) -> Vec<PassSet> {
        let mut sets = vec![PassSet::Step];
        let optional = [
            (self.viscosity.get().is_some(), PassSet::Viscosity),
            (self.volume.get().is_some(), PassSet::VolumeCorrection),
            (self.emit.get().is_some(), PassSet::Emitters),
            (self.obstacles.get().is_some(), PassSet::Obstacles),
            (self.surface.get().is_some(), PassSet::Surface),
            (self.ghost.get().is_some(), PassSet::GhostFluid),
            (self.tension.get().is_some(), PassSet::SurfaceTension),
        ];
        sets.extend(optional.iter().filter(|(c, _)| *c).map(|&(_, s)| s));
        sets
    }

    /// Compiles the optional passes of `set` now rather than when the first scene that needs them
    /// is built (an app that knows its scenes may pay for it at start-up); the step is compiled
    /// already. [`GpuError::Limit`] when the device is short of what they need.
    pub fn prepare(&self, set: PassSet) -> Result<(), GpuError> {
        match set {
            PassSet::Step => Ok(()),
            PassSet::Viscosity => self.viscosity().map(drop),
            PassSet::VolumeCorrection => self.volume().map(drop),
            PassSet::Emitters => self.emit().map(drop),
            PassSet::Obstacles => self.obstacles().map(drop),
            PassSet::Surface => self.surface().map(drop),
            PassSet::GhostFluid => self.ghost().map(drop),
            PassSet::SurfaceTension => self.tension().map(drop),
        }
    }

    /// A pressure pass on the shared pressure pipelines, with a solver uniform of its own.
    pub(crate) fn pressure_pass(&self) -> PressurePass {
        PressurePass::with_kernels(&self.device, self.pressure.clone())
    }

    /// The optional set `set`, compiled by `compile` the first time (after the limit check).
    fn optional<T: Clone>(
        &self,
        cell: &OnceLock<T>,
        set: PassSet,
        compile: impl FnOnce(&wgpu::Device) -> T,
    ) -> Result<T, GpuError> {
        if let Some(t) = cell.get() {
            return Ok(t.clone());
        }
        limits::check_set(&self.device, set)?;
        Ok(cell.get_or_init(|| compile(&self.device)).clone())
    }

    /// The viscosity pass.
    pub(crate) fn viscosity(&self) -> Result<Arc<ViscosityPass>, GpuError> {
        self.optional(&self.viscosity, PassSet::Viscosity, |d| {
            Arc::new(ViscosityPass::new(d))
        })
    }

    /// The volume correction.
    pub(crate) fn volume(&self) -> Result<Arc<VolumeKernels>, GpuError> {
        self.optional(&self.volume, PassSet::VolumeCorrection, |d| {
            Arc::new(VolumeKernels::new(d))
        })
    }

    /// The emitters and sinks.
    pub(crate) fn emit(&self) -> Result<Arc<EmitKernels>, GpuError> {
        self.optional(&self.emit, PassSet::Emitters, |d| {
            Arc::new(EmitKernels::new(d))
        })
    }

    /// The solid pass and the face-weighted grid passes.
    pub(crate) fn obstacles(&self) -> Result<(Arc<SolidPass>, Arc<SolidGridPass>), GpuError> {
        self.optional(&self.obstacles, PassSet::Obstacles, |d| {
            (Arc::new(SolidPass::new(d)), Arc::new(SolidGridPass::new(d)))
        })
    }

    /// The surface reconstruction's pipelines ([`crate::surface::GpuSurface::with_pipelines`]).
    pub fn surface(&self) -> Result<Arc<SurfacePipelines>, GpuError> {
        self.optional(&self.surface, PassSet::Surface, |d| {
            Arc::new(SurfacePipelines::new(d))
        })
    }

    /// The ghost-fluid free surface's level set and face passes.
    pub(crate) fn ghost(&self) -> Result<Arc<GhostPass>, GpuError> {
        self.optional(&self.ghost, PassSet::GhostFluid, |d| {
            Arc::new(GhostPass::new(d))
        })
    }

    /// Surface tension's curvature and face passes.
    pub(crate) fn tension(&self) -> Result<Arc<TensionPass>, GpuError> {
        self.optional(&self.tension, PassSet::SurfaceTension, |d| {
            Arc::new(TensionPass::new(d))
        })
    }

    /// G2P with the test-only fault hook compiled in (`sim/checks.rs`).
    pub(crate) fn g2p_fault_hook(&self) -> Arc<ComputeKernel> {
        self.g2p_fault
            .get_or_init(|| Arc::new(self.g2p.with_fault_hook(&self.device)))
            .clone()
    }
}
