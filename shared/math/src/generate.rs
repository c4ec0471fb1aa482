//! Seeded terrain generators: the rough ground a walker walks over, pure functions of their
//! parameters and a seed. Heights and slopes are analytic (no grid): every generator gives its
//! height and its gradient at any point in closed form, so the normal under a foot is exact and
//! the terrain mapper, the emulator and `minslip terrain` see one surface.
//!
//! The walking direction is +y (the body's forward axis, along which a positive pitch slope
//! rises, `terrain::Plane::from_slopes`); x is across it.
//!
//! - `rough`: gradient ("Perlin") noise summed over octaves (each half the feature length and
//!   half the amplitude of the last), scaled so that `|h| <= amplitude_m` everywhere;
//! - `slope`: an incline along and across the walking direction, with roughness;
//! - `steps`: a staircase along +y (risers of `height_m`, negative for one going down), each
//!   riser a smooth ramp `edge_m` long, with roughness;
//! - `boulders`: rounded blocks, at most one per cell of a `spacing_m` grid (the cell's seed
//!   decides whether it has one, where, how wide and how high), on rough ground;
//! - `crater-rim`: a long climb, a rounded rim and a descent into a crater floor, along +y.
//!
//! Noise and boulders are hashed from the seed and the lattice cell (a 64-bit mix, evaluated
//! per point: no table to build, no extent to choose, the same value on every machine).

mod noise;
mod params;
mod shapes;

use noise::{PERLIN_MAX, perlin, perlin_height};
use params::{Slot, slot};
use serde::{Deserialize, Serialize};
use shapes::{boulders, crater_profile, steps};

minslip_names::named! {
    /// Which generator (`[terrain] generator`, `--generator`).
    pub enum GeneratorKind: "terrain generator" {
        /// Multi-octave noise.
        Rough = "rough",
        /// An incline along and across the walking direction, with roughness.
        Slope = "slope",
        /// A staircase (or ledges going down), with roughness.
        Steps = "steps",
        /// Rounded blocks on rough ground.
        Boulders = "boulders",
        /// A long climb, a rim and a descent.
        CraterRim = "crater-rim",
    }
}

impl GeneratorKind {
    /// Its parameters' keys (each in [`RANGES`]); every kind has the roughness's three.
    pub fn params(self) -> &'static [&'static str] {
        match self {
            GeneratorKind::Rough => &["amplitude_m", "feature_m", "octaves"],
            GeneratorKind::Slope => &[
                "along_deg",
                "across_deg",
                "amplitude_m",
                "feature_m",
                "octaves",
            ],
            GeneratorKind::Steps => &[
                "height_m",
                "run_m",
                "first_m",
                "count",
                "edge_m",
                "amplitude_m",
                "feature_m",
                "octaves",
            ],
            GeneratorKind::Boulders => &[
                "spacing_m",
                "fill",
                "radius_m",
                "height_m",
                "amplitude_m",
                "feature_m",
                "octaves",
            ],
            GeneratorKind::CraterRim => &[
                "climb_deg",
                "climb_length_m",
                "rim_width_m",
                "descent_deg",
                "descent_length_m",
                "amplitude_m",
                "feature_m",
                "octaves",
            ],
        }
    }
}

/// Why a parameter could not be set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetError {
    /// A key that is not a parameter of the generator it was given for.
    #[error("{key} is not a parameter of generator {kind} (its parameters: {})", kind.params().join(", "))]
    Unknown {
        /// The key.
        key: String,
        /// The generator.
        kind: GeneratorKind,
    },
    /// A count that is not a whole number.
    #[error("{key} = {value} must be a whole number")]
    NotWhole {
        /// The key.
        key: String,
        /// Its value.
        value: f64,
    },
}

/// A generator and its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Generator {
    /// Multi-octave noise.
    Rough(Rough),
    /// An incline with roughness.
    Slope(Slope),
    /// A staircase with roughness.
    Steps(Steps),
    /// Rounded blocks on rough ground.
    Boulders(Boulders),
    /// A climb, a rim and a descent.
    CraterRim(CraterRim),
}

/// Roughness: noise of at most `amplitude_m` whose largest features are `feature_m` long.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rough {
    /// Peak height of the noise, m (`|h| <= amplitude_m`).
    pub amplitude_m: f64,
    /// The first octave's wavelength, m.
    pub feature_m: f64,
    /// Octaves summed.
    pub octaves: u32,
}

/// An incline: `along_deg` rising towards +y, `across_deg` rising towards +x.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Slope {
    /// Slope along the walking direction, deg.
    pub along_deg: f64,
    /// Slope across it, deg.
    pub across_deg: f64,
    /// Its roughness.
    pub rough: Rough,
}

/// A staircase along +y from `first_m`: `count` risers of `height_m`, treads `run_m` long.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Steps {
    /// Riser height, m (negative: down).
    pub height_m: f64,
    /// Tread length, m.
    pub run_m: f64,
    /// Where the first riser starts, m along +y.
    pub first_m: f64,
    /// Risers.
    pub count: u32,
    /// A riser's ramp length, m.
    pub edge_m: f64,
    /// The roughness on top.
    pub rough: Rough,
}

/// Rounded blocks: one cell of `spacing_m` in `1 / fill` has one, of radius up to `radius_m`
/// and height up to `height_m`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Boulders {
    /// The cell size, m (the mean distance between boulders at `fill` 1).
    pub spacing_m: f64,
    /// Share of the cells with a boulder.
    pub fill: f64,
    /// Largest radius, m.
    pub radius_m: f64,
    /// Largest height, m.
    pub height_m: f64,
    /// The ground between them.
    pub rough: Rough,
}

/// A climb of `climb_length_m` at `climb_deg` from y = 0, a rim `rim_width_m` wide, then a
/// descent of `descent_length_m` at `descent_deg` to a flat floor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CraterRim {
    /// The climb's slope, deg.
    pub climb_deg: f64,
    /// Its length along y, m.
    pub climb_length_m: f64,
    /// The rim's width (where the slope turns from climb to descent), m.
    pub rim_width_m: f64,
    /// The descent's slope, deg.
    pub descent_deg: f64,
    /// Its length along y, m.
    pub descent_length_m: f64,
    /// The roughness on top.
    pub rough: Rough,
}

/// A parameter outside its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{name} = {value} is outside {lo} ..= {hi}")]
pub struct ParamError {
    /// The parameter (its rig key).
    pub name: &'static str,
    /// Its value.
    pub value: f64,
    /// Lowest allowed.
    pub lo: f64,
    /// Highest allowed.
    pub hi: f64,
}

/// The range of every parameter, by rig key: `(name, lo, hi)`. One table for the checks, the
/// rig's error messages and the docs.
pub const RANGES: &[(&str, f64, f64)] = &[
    ("amplitude_m", 0.0, 0.5),
    ("feature_m", 0.05, 50.0),
    ("octaves", 1.0, 8.0),
    ("along_deg", -35.0, 35.0),
    ("across_deg", -35.0, 35.0),
    ("height_m", -0.3, 0.3),
    ("run_m", 0.1, 10.0),
    ("first_m", -100.0, 100.0),
    ("count", 1.0, 1000.0),
    ("edge_m", 0.005, 0.5),
    ("spacing_m", 0.2, 20.0),
    ("fill", 0.0, 1.0),
    ("radius_m", 0.02, 5.0),
    ("climb_deg", 0.0, 35.0),
    ("climb_length_m", 0.5, 500.0),
    ("rim_width_m", 0.1, 50.0),
    ("descent_deg", 0.0, 35.0),
    ("descent_length_m", 0.5, 500.0),
];

/// Checks parameter `name` against [`RANGES`].
pub fn check(name: &'static str, value: f64) -> Result<f64, ParamError> {
    let (lo, hi) = RANGES
        .iter()
        .find(|(n, ..)| *n == name)
        .map_or((f64::NEG_INFINITY, f64::INFINITY), |&(_, lo, hi)| (lo, hi));
    if value.is_finite() && value >= lo && value <= hi {
        Ok(value)
    } else {
        Err(ParamError {
            name,
            value,
            lo,
            hi,
        })
    }
}

impl Rough {
    /// No roughness.
    pub const NONE: Rough = Rough {
        amplitude_m: 0.0,
        feature_m: 1.0,
        octaves: 1,
    };

    fn checked(self) -> Result<Self, ParamError> {
        check("amplitude_m", self.amplitude_m)?;
        check("feature_m", self.feature_m)?;
        check("octaves", f64::from(self.octaves))?;
        Ok(self)
    }

    /// Height and gradient `(h, dh/dx, dh/dy)` at (x, y) for `seed`.
    fn eval(&self, seed: u64, x: f64, y: f64) -> (f64, f64, f64) {
        if self.amplitude_m == 0.0 {
            return (0.0, 0.0, 0.0);
        }
        let (mut h, mut gx, mut gy, mut norm) = (0.0, 0.0, 0.0, 0.0);
        let mut freq = 1.0 / self.feature_m;
        let mut amp = 1.0;
        for o in 0..self.octaves {
            let (n, nx, ny) = perlin(seed.wrapping_add(u64::from(o) * 0x9E37), x * freq, y * freq);
            h += amp * n;
            gx += amp * nx * freq;
            gy += amp * ny * freq;
            norm += amp;
            freq *= 2.0;
            amp *= 0.5;
        }
        // Each octave is within +-PERLIN_MAX: the sum scaled to +-amplitude.
        let k = self.amplitude_m / (norm * PERLIN_MAX);
        (h * k, gx * k, gy * k)
    }

    /// [`Rough::eval`]'s height alone.
    fn height(&self, seed: u64, x: f64, y: f64) -> f64 {
        if self.amplitude_m == 0.0 {
            return 0.0;
        }
        let (mut h, mut norm) = (0.0, 0.0);
        let mut freq = 1.0 / self.feature_m;
        let mut amp = 1.0;
        for o in 0..self.octaves {
            h += amp * perlin_height(seed.wrapping_add(u64::from(o) * 0x9E37), x * freq, y * freq);
            norm += amp;
            freq *= 2.0;
            amp *= 0.5;
        }
        h * (self.amplitude_m / (norm * PERLIN_MAX))
    }

    /// The shortest wavelength, m.
    fn finest_m(&self) -> f64 {
        if self.amplitude_m == 0.0 {
            return f64::INFINITY;
        }
        self.feature_m / f64::from(1u32 << (self.octaves.clamp(1, 8) - 1))
    }
}

impl Generator {
    /// `kind` with its default parameters.
    pub fn defaults(kind: GeneratorKind) -> Self {
        let rough = |amplitude_m| Rough {
            amplitude_m,
            feature_m: 1.5,
            octaves: 3,
        };
        match kind {
            GeneratorKind::Rough => Generator::Rough(Rough {
                amplitude_m: 0.05,
                feature_m: 2.0,
                octaves: 4,
            }),
            GeneratorKind::Slope => Generator::Slope(Slope {
                along_deg: 15.0,
                across_deg: 0.0,
                rough: rough(0.02),
            }),
            GeneratorKind::Steps => Generator::Steps(Steps {
                height_m: 0.15,
                run_m: 1.0,
                first_m: 1.0,
                count: 10,
                edge_m: 0.03,
                rough: rough(0.005),
            }),
            GeneratorKind::Boulders => Generator::Boulders(Boulders {
                spacing_m: 1.5,
                fill: 0.5,
                radius_m: 0.35,
                height_m: 0.2,
                rough: rough(0.02),
            }),
            GeneratorKind::CraterRim => Generator::CraterRim(CraterRim {
                climb_deg: 20.0,
                climb_length_m: 15.0,
                rim_width_m: 2.0,
                descent_deg: 25.0,
                descent_length_m: 8.0,
                rough: rough(0.03),
            }),
        }
    }

    /// Which generator.
    pub fn kind(&self) -> GeneratorKind {
        match self {
            Generator::Rough(_) => GeneratorKind::Rough,
            Generator::Slope(_) => GeneratorKind::Slope,
            Generator::Steps(_) => GeneratorKind::Steps,
            Generator::Boulders(_) => GeneratorKind::Boulders,
            Generator::CraterRim(_) => GeneratorKind::CraterRim,
        }
    }

    /// Sets parameter `key` (one of [`GeneratorKind::params`]) to `value`, unchecked against
    /// its range (see [`Generator::checked`]); a count must be a whole number.
    pub fn set(&mut self, key: &str, value: f64) -> Result<(), SetError> {
        let kind = self.kind();
        match slot(self, key) {
            Some(Slot::Real(f)) => *f = value,
            Some(Slot::Count(n)) => {
                if !(value.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&value)) {
                    return Err(SetError::NotWhole {
                        key: key.to_string(),
                        value,
                    });
                }
                *n = value as u32;
            }
            None => {
                return Err(SetError::Unknown {
                    key: key.to_string(),
                    kind,
                });
            }
        }
        Ok(())
    }

    /// Each parameter's key and value, in [`GeneratorKind::params`] order (what a rig file
    /// or a report says of it).
    pub fn params(&self) -> Vec<(&'static str, f64)> {
        let mut g = *self;
        self.kind()
            .params()
            .iter()
            .filter_map(|&k| match slot(&mut g, k)? {
                Slot::Real(f) => Some((k, *f)),
                Slot::Count(n) => Some((k, f64::from(*n))),
            })
            .collect()
    }

    /// The generator, its parameters checked against [`RANGES`] and each other.
    pub fn checked(self) -> Result<Self, ParamError> {
        match &self {
            Generator::Rough(r) => {
                r.checked()?;
            }
            Generator::Slope(s) => {
                check("along_deg", s.along_deg)?;
                check("across_deg", s.across_deg)?;
                s.rough.checked()?;
            }
            Generator::Steps(s) => {
                check("height_m", s.height_m)?;
                check("run_m", s.run_m)?;
                check("first_m", s.first_m)?;
                check("count", f64::from(s.count))?;
                check("edge_m", s.edge_m)?;
                // A ramp longer than its tread would merge the risers.
                if s.edge_m > s.run_m {
                    return Err(ParamError {
                        name: "edge_m",
                        value: s.edge_m,
                        lo: 0.005,
                        hi: s.run_m,
                    });
                }
                s.rough.checked()?;
            }
            Generator::Boulders(b) => {
                check("spacing_m", b.spacing_m)?;
                check("fill", b.fill)?;
                check("radius_m", b.radius_m)?;
                check("height_m", b.height_m)?;
                // A block stands up (a pit would be hidden by the ground around it).
                if b.height_m < 0.02 {
                    return Err(ParamError {
                        name: "height_m",
                        value: b.height_m,
                        lo: 0.02,
                        hi: 0.3,
                    });
                }
                // A boulder stays inside its cell, so a point sees its own cell's and its
                // neighbours' only.
                if b.radius_m > 0.5 * b.spacing_m {
                    return Err(ParamError {
                        name: "radius_m",
                        value: b.radius_m,
                        lo: 0.02,
                        hi: 0.5 * b.spacing_m,
                    });
                }
                b.rough.checked()?;
            }
            Generator::CraterRim(c) => {
                check("climb_deg", c.climb_deg)?;
                check("climb_length_m", c.climb_length_m)?;
                check("rim_width_m", c.rim_width_m)?;
                check("descent_deg", c.descent_deg)?;
                check("descent_length_m", c.descent_length_m)?;
                c.rough.checked()?;
            }
        }
        Ok(self)
    }

    /// Its name in rig files and on the command line.
    pub fn name(&self) -> &'static str {
        self.kind().as_str()
    }

    /// Height and gradient `(h, dh/dx, dh/dy)` at (x, y) for `seed`.
    pub fn eval(&self, seed: u64, x: f64, y: f64) -> (f64, f64, f64) {
        match self {
            Generator::Rough(r) => r.eval(seed, x, y),
            Generator::Slope(s) => {
                let (h, gx, gy) = s.rough.eval(seed, x, y);
                let (ta, tc) = (
                    s.along_deg.to_radians().tan(),
                    s.across_deg.to_radians().tan(),
                );
                (h + ta * y + tc * x, gx + tc, gy + ta)
            }
            Generator::Steps(s) => {
                let (h, gx, gy) = s.rough.eval(seed, x, y);
                let (sh, sg) = steps(s, y);
                (h + sh, gx, gy + sg)
            }
            Generator::Boulders(b) => {
                let (h, gx, gy) = b.rough.eval(seed, x, y);
                let (bh, bx, by) = boulders(b, seed, x, y);
                (h + bh, gx + bx, gy + by)
            }
            Generator::CraterRim(c) => {
                let (h, gx, gy) = c.rough.eval(seed, x, y);
                let (ph, pg) = crater_profile(c, y);
                (h + ph, gx, gy + pg)
            }
        }
    }

    /// [`Generator::eval`]'s height alone (the same value, for less work: the ray march's).
    pub fn height(&self, seed: u64, x: f64, y: f64) -> f64 {
        match self {
            Generator::Rough(r) => r.height(seed, x, y),
            Generator::Slope(s) => {
                let (ta, tc) = (
                    s.along_deg.to_radians().tan(),
                    s.across_deg.to_radians().tan(),
                );
                s.rough.height(seed, x, y) + ta * y + tc * x
            }
            Generator::Steps(s) => s.rough.height(seed, x, y) + steps(s, y).0,
            Generator::Boulders(b) => b.rough.height(seed, x, y) + boulders(b, seed, x, y).0,
            Generator::CraterRim(c) => c.rough.height(seed, x, y) + crater_profile(c, y).0,
        }
    }

    /// The shortest length over which the surface changes: a ray marching it steps a quarter
    /// of this.
    pub fn finest_m(&self) -> f64 {
        let f = match self {
            Generator::Rough(r) => r.finest_m(),
            Generator::Slope(s) => s.rough.finest_m(),
            Generator::Steps(s) => s.rough.finest_m().min(s.edge_m),
            Generator::Boulders(b) => b.rough.finest_m().min(0.5 * b.radius_m),
            Generator::CraterRim(c) => c.rough.finest_m().min(c.rim_width_m),
        };
        f.min(10.0)
    }
}

/// A generated terrain: a checked generator and its seed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Generated {
    generator: Generator,
    seed: u64,
}

impl Generated {
    /// Checks `generator`'s parameters.
    pub fn new(generator: Generator, seed: u64) -> Result<Self, ParamError> {
        Ok(Self {
            generator: generator.checked()?,
            seed,
        })
    }

    /// The generator.
    pub fn generator(&self) -> &Generator {
        &self.generator
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Height at (x, y), m.
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        self.generator.height(self.seed, x, y)
    }

    /// Gradient `(dh/dx, dh/dy)` at (x, y).
    pub fn gradient_at(&self, x: f64, y: f64) -> (f64, f64) {
        let (_, gx, gy) = self.generator.eval(self.seed, x, y);
        (gx, gy)
    }

    /// Height and unit upward normal at (x, y), from one evaluation of the field.
    pub fn height_normal_at(&self, x: f64, y: f64) -> (f64, nalgebra::Vector3<f64>) {
        let (h, gx, gy) = self.generator.eval(self.seed, x, y);
        (h, nalgebra::Vector3::new(-gx, -gy, 1.0).normalize())
    }

    /// Unit upward normal at (x, y).
    pub fn normal_at(&self, x: f64, y: f64) -> nalgebra::Vector3<f64> {
        let (gx, gy) = self.gradient_at(x, y);
        nalgebra::Vector3::new(-gx, -gy, 1.0).normalize()
    }
}

#[cfg(test)]
mod tests;
