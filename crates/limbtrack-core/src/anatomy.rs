//! The base frame's axes as anatomical directions (`[base] axes = ["down", "forward",
//! "right"]`): what says which side of a model is the subject's left. A DH chain is
//! right-handed, so of the 48 ways to name three axes only the 24 with x × y = z describe it;
//! the rest are a mirror image, whose left limbs would lie on the right.

use crate::error::{Error, Result};
use nalgebra::Vector3;

/// An anatomical direction of the subject, as the base frame sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    Up,
    Down,
    Forward,
    Backward,
    Left,
    Right,
}

impl Direction {
    pub const ALL: [Direction; 6] =
        [Direction::Up, Direction::Down, Direction::Forward, Direction::Backward, Direction::Left, Direction::Right];

    pub fn name(self) -> &'static str {
        match self {
            Direction::Up => "up",
            Direction::Down => "down",
            Direction::Forward => "forward",
            Direction::Backward => "backward",
            Direction::Left => "left",
            Direction::Right => "right",
        }
    }

    pub fn parse(word: &str) -> Option<Direction> {
        Direction::ALL.into_iter().find(|d| d.name() == word)
    }

    /// The direction in a right-handed frame with x forward, y left, z up (forward × left =
    /// up): the sign and the axis of the subject's own frame.
    fn in_subject_frame(self) -> Vector3<f64> {
        match self {
            Direction::Forward => Vector3::x(),
            Direction::Backward => -Vector3::x(),
            Direction::Left => Vector3::y(),
            Direction::Right => -Vector3::y(),
            Direction::Up => Vector3::z(),
            Direction::Down => -Vector3::z(),
        }
    }
}

/// The anatomical direction of each base axis, checked to be a right-handed frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Anatomy {
    pub axes: [Direction; 3],
}

impl Anatomy {
    /// From the words of `[base] axes`; `gravity` (base frame) must point within 45 degrees
    /// of "down", since a model's sides are only as true as its vertical.
    pub fn from_words(words: &[String], gravity: &Vector3<f64>) -> Result<Anatomy> {
        let choices = Direction::ALL.map(Direction::name).join(", ");
        let [x, y, z] = words else {
            return Err(Error::Model(format!(
                "[base] axes = {words:?}: name the directions of the base's x, y and z, three of {choices}"
            )));
        };
        let parse = |word: &String| {
            Direction::parse(word).ok_or_else(|| Error::Model(format!("[base] axes: {word:?} is not one of {choices}")))
        };
        let anatomy = Anatomy { axes: [parse(x)?, parse(y)?, parse(z)?] };
        let [ex, ey, ez] = anatomy.axes.map(Direction::in_subject_frame);
        if ex.dot(&ey) != 0.0 || ex.dot(&ez) != 0.0 || ey.dot(&ez) != 0.0 {
            return Err(Error::Model(format!(
                "[base] axes = {words:?}: each axis needs its own direction, one of up/down, one of \
                 forward/backward and one of left/right"
            )));
        }
        if ex.cross(&ey) != ez {
            let mirrored = Direction::ALL.into_iter().find(|d| d.in_subject_frame() == -ez).map_or("", Direction::name);
            return Err(Error::Model(format!(
                "[base] axes = {words:?} is a left-handed frame, the mirror image of the right-handed \
                 frame of the kinematics: with x {x} and y {y}, z points {mirrored}; give \"{mirrored}\" \
                 as the third axis (and check that each limb's side then matches its name)"
            )));
        }
        let down = anatomy.base_direction(Direction::Down);
        let g = gravity.normalize();
        let angle = g.dot(&down).clamp(-1.0, 1.0).acos().to_degrees();
        if !(angle <= 45.0) {
            return Err(Error::Model(format!(
                "[base] axes = {words:?}: gravity {gravity:?} points {angle:.0} degrees away from the \
                 declared \"down\"; name the axes as the base frame has them (gravity points down)",
                gravity = [gravity.x, gravity.y, gravity.z]
            )));
        }
        Ok(anatomy)
    }

    /// A unit vector along an anatomical direction, in base coordinates.
    pub fn base_direction(&self, direction: Direction) -> Vector3<f64> {
        let target = direction.in_subject_frame();
        let mut v = Vector3::zeros();
        for (k, axis) in self.axes.iter().enumerate() {
            v[k] = axis.in_subject_frame().dot(&target);
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(w: [&str; 3]) -> Vec<String> {
        w.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn a_right_handed_naming_maps_each_direction_to_its_axis() {
        let g = Vector3::new(9.81, 0.0, 0.0);
        let a = Anatomy::from_words(&words(["down", "forward", "right"]), &g).unwrap();
        assert_eq!(a.base_direction(Direction::Down), Vector3::x());
        assert_eq!(a.base_direction(Direction::Up), -Vector3::x());
        assert_eq!(a.base_direction(Direction::Forward), Vector3::y());
        assert_eq!(a.base_direction(Direction::Right), Vector3::z());
        assert_eq!(a.base_direction(Direction::Left), -Vector3::z());
    }

    #[test]
    fn exactly_half_of_the_namings_are_right_handed() {
        let mut right_handed = 0;
        for x in Direction::ALL {
            for y in Direction::ALL {
                for z in Direction::ALL {
                    let (ex, ey, ez) = (x.in_subject_frame(), y.in_subject_frame(), z.in_subject_frame());
                    // Gravity along the declared "down", whichever axis that is.
                    let g = Anatomy { axes: [x, y, z] }.base_direction(Direction::Down) * 9.81;
                    if Anatomy::from_words(&words([x.name(), y.name(), z.name()]), &g).is_ok() {
                        right_handed += 1;
                        assert_eq!(ex.cross(&ey), ez);
                    }
                }
            }
        }
        assert_eq!(right_handed, 24);
    }

    #[test]
    fn a_mirror_image_is_refused_with_the_axis_that_fixes_it() {
        let g = Vector3::new(9.81, 0.0, 0.0);
        let e = Anatomy::from_words(&words(["down", "forward", "left"]), &g).unwrap_err().to_string();
        assert!(e.contains("left-handed") && e.contains("give \"right\""), "{e}");
        let e = Anatomy::from_words(&words(["up", "forward", "left"]), &g).unwrap_err().to_string();
        assert!(e.contains("180 degrees away"), "{e}");
        let e = Anatomy::from_words(&words(["down", "down", "left"]), &g).unwrap_err().to_string();
        assert!(e.contains("its own direction"), "{e}");
        let e = Anatomy::from_words(&words(["down", "ahead", "left"]), &g).unwrap_err().to_string();
        assert!(e.contains("\"ahead\" is not one of"), "{e}");
    }
}
