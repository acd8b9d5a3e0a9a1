//! # dct-paper
//!
//! Reproduces the results of Liu et al., "Modeling and simulation study of a novel
//! electromechanical clutch actuation system" (Adv. Mech. Eng. 9(8), 2017) from the
//! workspace's models: the actuator's Figures 13-20, the closed-loop stability scan and the
//! table of the paper's values against ours ([`actuator`], physics in `dct-actuator`), and
//! the 1 -> 2 upshift's Figures 21 and 22 ([`shift`], closed loop in `dct-sim`). Everything
//! is written as CSV, plus PNG ([`plot`]) when the font is installed.
//!
//! It is a crate of its own so that the physics crates stay free of plotting, file output
//! and command-line parsing; the `dct-paper` binary is its command line.
#![forbid(unsafe_code)]

pub mod actuator;
/// The figures' PNG drawing (its own crate: `dct-sim sweep` draws with it too).
pub use dct_plot as plot;
pub mod shift;
