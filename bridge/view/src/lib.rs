//! # handsim-view
//!
//! What a person looks at: bus messages ⇒ a Rerun recording, and PNG figures. The only crate
//! that knows Rerun and plotters.
//!
//! * [`viewer`] — [`RunViewer`]: description, ground truths, events and round trips ⇒ a Rerun
//!   recording (an `.rrd` and/or a live viewer); the scene is chosen once, from the
//!   description's space: the planar scene and the 3-D one ([`viewer::spatial`]) each bring
//!   their entities, series and views, [`viewer::events`] words the events;
//! * [`feed`] — the view as a [`handsim_wire::MessageSink`] of the bus recorder (a lossy queue,
//!   a viewer thread in the idle class), and [`feed::replay`] for a recorded log;
//! * [`plot`] — PNG figures of a planar run in the papers' layout.

pub mod feed;
pub mod plot;
pub mod viewer;

pub use feed::ViewerFeed;
pub use viewer::{RunViewer, ViewerError, ViewerOptions, ViewerSinks, DEFAULT_SCENE_RATE_HZ};
