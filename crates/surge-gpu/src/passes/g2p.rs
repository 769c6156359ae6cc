//! Pass module `g2p` (being written).
