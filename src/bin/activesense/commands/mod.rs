//! One file per command of the program; `main.rs` parses the arguments and
//! calls these, which print.

pub(crate) mod bench;
pub(crate) mod devices;
pub(crate) mod plan;
pub(crate) mod simulate;
pub(crate) mod study;
pub(crate) mod tactile;
