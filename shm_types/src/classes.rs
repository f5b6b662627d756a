//! Object classes (RADDet / COCO names), stored as `u8` in shared memory.

/// Object class. `Unknown` is what a radar-only detection or track has.
#[repr(u8)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ObjectClass {
    /// No class known (radar-only).
    #[default]
    Unknown = 0,
    /// person
    Person = 1,
    /// bicycle
    Bicycle = 2,
    /// car
    Car = 3,
    /// motorcycle
    Motorcycle = 4,
    /// bus
    Bus = 5,
    /// truck
    Truck = 6,
}

impl ObjectClass {
    /// Every known class (without `Unknown`).
    pub const KNOWN: [ObjectClass; 6] = [
        ObjectClass::Person,
        ObjectClass::Bicycle,
        ObjectClass::Car,
        ObjectClass::Motorcycle,
        ObjectClass::Bus,
        ObjectClass::Truck,
    ];

    /// Decodes the `u8` stored in shared memory; out-of-range values are `Unknown`.
    pub fn from_u8(v: u8) -> Self {
        match v {
            1 => Self::Person,
            2 => Self::Bicycle,
            3 => Self::Car,
            4 => Self::Motorcycle,
            5 => Self::Bus,
            6 => Self::Truck,
            _ => Self::Unknown,
        }
    }

    /// Car, bus or truck: an extended object, whose radar detections come from whichever of its
    /// faces and corners the CFAR picks, metres from its centre.
    pub fn is_vehicle(self) -> bool {
        matches!(self, Self::Car | Self::Bus | Self::Truck)
    }

    /// The RADDet/COCO name (`"unknown"` for `Unknown`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Unknown => "unknown",
            Self::Person => "person",
            Self::Bicycle => "bicycle",
            Self::Car => "car",
            Self::Motorcycle => "motorcycle",
            Self::Bus => "bus",
            Self::Truck => "truck",
        }
    }

    /// Parses a class name (case-insensitive); `None` for names outside the six classes
    /// (`"unknown"` parses to `Unknown`).
    pub fn from_name(name: &str) -> Option<Self> {
        let n = name.trim().to_ascii_lowercase();
        if n == "unknown" {
            return Some(Self::Unknown);
        }
        Self::KNOWN.into_iter().find(|c| c.name() == n)
    }

    /// The class of a COCO-80 class index (YOLO default order), if it is one of ours.
    pub fn from_coco_index(i: usize) -> Option<Self> {
        match i {
            0 => Some(Self::Person),
            1 => Some(Self::Bicycle),
            2 => Some(Self::Car),
            3 => Some(Self::Motorcycle),
            5 => Some(Self::Bus),
            7 => Some(Self::Truck),
            _ => None,
        }
    }

    /// The category-consistency rule: two classes may describe the same object unless both are
    /// known and differ.
    pub fn compatible(self, other: Self) -> bool {
        self == Self::Unknown || other == Self::Unknown || self == other
    }
}

impl std::fmt::Display for ObjectClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips() {
        for c in ObjectClass::KNOWN {
            assert_eq!(ObjectClass::from_u8(c as u8), c);
            assert_eq!(ObjectClass::from_name(c.name()), Some(c));
        }
        assert_eq!(ObjectClass::from_u8(200), ObjectClass::Unknown);
        assert_eq!(ObjectClass::from_name("Car"), Some(ObjectClass::Car));
        assert_eq!(ObjectClass::from_name("dog"), None);
        assert_eq!(ObjectClass::from_coco_index(7), Some(ObjectClass::Truck));
        assert_eq!(ObjectClass::from_coco_index(6), None);
    }

    #[test]
    fn category_consistency() {
        use ObjectClass::*;
        assert!(Person.compatible(Person));
        assert!(!Person.compatible(Car));
        assert!(Unknown.compatible(Car));
        assert!(Truck.compatible(Unknown));
    }
}
