//! handsim bridge
