//! Colours that mean the same in every view (`docs/monitoring.md` lists
//! them): each robot its own (its part, arm, station, series), the plan grey, the magnified error magenta,
//! rejected red; fingers green once locked, amber while they move.

use rerun::Color;

/// The robots' colours, in the order of `cell.toml`: blue, orange, then
/// teal and violet for a third and fourth.
const ROBOTS: [(u8, u8, u8); 4] = [(45, 115, 225), (235, 130, 30), (20, 160, 150), (140, 90, 200)];

/// The colour of the robot at `index` in `cell.toml` (its part, its arm,
/// its series).
pub fn robot(index: usize) -> Color {
    let (r, g, b) = ROBOTS[index % ROBOTS.len()];
    Color::from_rgb(r, g, b)
}

/// Where the plan puts the part (its nominal outline).
pub fn nominal() -> Color {
    Color::from_rgb(140, 140, 140)
}
/// The part's error from the plan, magnified ([`crate::recorder::ERROR_MAGNIFICATION`]).
pub fn magnified_error() -> Color {
    Color::from_rgb(215, 40, 160)
}
/// A grasp the solver rejected, a trial that failed.
pub fn rejected() -> Color {
    Color::from_rgb(200, 60, 60)
}
/// The grasp a job uses, in the plans view.
pub fn chosen() -> Color {
    Color::from_rgb(30, 30, 40)
}
/// Candidate grasps other than the chosen one: faint.
pub fn candidate() -> Color {
    Color::from_unmultiplied_rgba(120, 130, 160, 90)
}
/// A finger: green once locked, amber while it moves.
pub fn finger(locked: bool) -> Color {
    if locked {
        Color::from_rgb(40, 200, 80)
    } else {
        Color::from_rgb(230, 160, 30)
    }
}
pub fn finger_body() -> Color {
    Color::from_rgb(120, 120, 130)
}
/// Contact force arrows.
pub fn force() -> Color {
    Color::from_rgb(250, 200, 20)
}
/// The joining zone.
pub fn joining() -> Color {
    Color::from_rgb(90, 90, 90)
}
