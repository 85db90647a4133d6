//! The wall-clock deadline of the anytime searches (refine and exact).

use crate::error::Result;
use std::time::{Duration, Instant};

/// A wall-clock deadline for the anytime searches (refine and exact): `None`
/// runs to the end.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Deadline(pub Option<Instant>);

impl Deadline {
    /// No deadline.
    pub const NONE: Deadline = Deadline(None);

    /// `seconds` from now; an error for a negative, non-finite or absurd
    /// (over a year) number.
    pub fn after(seconds: f64) -> Result<Deadline> {
        if !(seconds.is_finite() && (0.0..=3.2e7).contains(&seconds)) {
            return Err(crate::Error::invalid(
                "deadline",
                format!("must be a number of seconds in [0, 3.2e7], got {seconds}"),
            ));
        }
        Ok(Deadline(Some(Instant::now() + Duration::from_secs_f64(seconds))))
    }

    /// Whether the deadline has passed.
    #[inline]
    pub fn passed(&self) -> bool {
        self.0.is_some_and(|t| Instant::now() >= t)
    }
}
