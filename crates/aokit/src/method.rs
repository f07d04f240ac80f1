//! What every AO method implements, so the registry, the CLI and the evaluator treat all alike.
//!
//! Data flows one way: a [`Scene`] → [`AoMethod::prepare`] (BVH, fields, trees) → a
//! [`PreparedAo`] → [`PreparedAo::evaluate`] on [`Receivers`] → an [`AoOutput`] of visibilities
//! (1 = open). [`FrameSequence`] carries a prepared method through the frames of an animation.

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::raster::{Camera, GBuffer};
use crate::scene::Scene;
use glam::Vec3;
use std::borrow::Cow;
use std::collections::BTreeMap;

/// The kinds of receivers a method can produce values for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReceiverKind {
    /// Every vertex of the prepared scene, one value per input position, in input order.
    Vertices,
    /// Arbitrary points with unit normals.
    Points,
    /// Pixels of a camera view: the first surface hit, then AO there.
    Pixels,
}

/// Where values are wanted.
#[derive(Debug, Clone, Copy)]
pub enum Receivers<'a> {
    Vertices,
    Points {
        positions: &'a [Vec3],
        normals: &'a [Vec3],
    },
    Pixels {
        camera: &'a Camera,
        width: u32,
        height: u32,
    },
    /// Pixels of G-buffers already rendered (the first layer and, for methods that peel, the
    /// layers behind it): what a renderer hands an image-space method each frame. Methods that
    /// trace the pixels' rays take the first layer's camera and size.
    Rendered(&'a [GBuffer]),
}

impl<'a> Receivers<'a> {
    /// The G-buffer of pixel receivers over a prepared method's `mesh`: the first step of
    /// every image-space method; `method` names it in the error for other receivers. Rendered
    /// receivers are borrowed as they are.
    pub fn gbuffer(&self, method: &str, mesh: &Mesh) -> Result<Cow<'a, GBuffer>> {
        Ok(match self.gbuffer_layers(method, mesh, 1)? {
            Cow::Borrowed(layers) => Cow::Borrowed(&layers[0]),
            Cow::Owned(mut layers) => Cow::Owned(layers.pop().expect("one layer")),
        })
    }

    /// [`Receivers::gbuffer`] with `layers` depth-peeled layers ([`GBuffer::render_layers`]);
    /// rendered receivers must hold at least that many.
    pub fn gbuffer_layers(
        &self,
        method: &str,
        mesh: &Mesh,
        layers: u32,
    ) -> Result<Cow<'a, [GBuffer]>> {
        match *self {
            Receivers::Pixels {
                camera,
                width,
                height,
            } => {
                camera.validate().map_err(Error::parameter)?;
                Ok(Cow::Owned(GBuffer::render_layers(
                    mesh, camera, width, height, layers,
                )))
            }
            Receivers::Rendered(given) => {
                if given.len() < layers as usize {
                    return Err(Error::parameter(format!(
                        "{method}: {layers} rendered layers needed, {} given",
                        given.len()
                    )));
                }
                Ok(Cow::Borrowed(&given[..layers as usize]))
            }
            _ => Err(Error::parameter(format!("{method}: pixel receivers only"))),
        }
    }

    pub fn kind(&self) -> ReceiverKind {
        match self {
            Receivers::Vertices => ReceiverKind::Vertices,
            Receivers::Points { .. } => ReceiverKind::Points,
            Receivers::Pixels { .. } | Receivers::Rendered(_) => ReceiverKind::Pixels,
        }
    }
}

/// A method's description, for listings, reports and validation.
#[derive(Debug, Clone)]
pub struct MethodInfo {
    /// Registry name, e.g. `reference`.
    pub name: &'static str,
    pub title: &'static str,
    /// The paper (authors, title, year) and the report's section.
    pub paper: &'static str,
    pub receivers: &'static [ReceiverKind],
    pub params: &'static [ParamSpec],
    /// Named parameter sets (`--preset NAME`); those marked `compare` are `aokit compare`'s
    /// default rows.
    pub presets: &'static [Preset],
    /// The method computes occlusion by the scene's *other* objects only (inter-object AO):
    /// comparisons judge it against the reference with `occluders=others`.
    pub inter_object: bool,
    /// The method's row of the report's Table 1, as the report states it (None for methods
    /// beyond the report).
    pub survey: Option<SurveyRow>,
    /// The cost's growth as its paper or the report states it, e.g. `O(n_v log n_v)`.
    pub complexity: &'static str,
    /// What `aokit report` varies to measure that growth.
    pub scaling: Scaling,
    /// How close to the reference the method's defaults must come on the conformance corpus
    /// ([`crate::eval::conformance`]), per receiver kind, and where it is known not to.
    pub conformance: Conformance,
}

/// A method's declared accuracy: the largest RMSE against the reference (its own noise removed)
/// that its default parameters may give on any class of the conformance corpus, per receiver
/// kind it declares (`None` for a kind it declares is a failure of the matrix), and the classes
/// it is known not to handle, with the error measured there.
#[derive(Debug, Clone, Copy)]
pub struct Conformance {
    pub vertices: Option<f32>,
    pub points: Option<f32>,
    pub pixels: Option<f32>,
    pub limits: &'static [KnownLimit],
}

/// A class of assets a method is fundamentally unable to handle.
#[derive(Debug, Clone, Copy)]
pub struct KnownLimit {
    /// The corpus class (e.g. `hidden-interior`).
    pub class: &'static str,
    pub receivers: ReceiverKind,
    /// The RMSE measured when the limit was recorded; a cell more than a quarter (plus 0.005)
    /// above it is a regression, not the limit.
    pub rmse: f32,
    /// Why, in a few words.
    pub why: &'static str,
}

/// A row of the report's Table 1 (§4.2): the symbols as printed there.
#[derive(Debug, Clone, Copy)]
pub struct SurveyRow {
    /// The report's section, e.g. `2.1`.
    pub section: &'static str,
    /// `object`, `vertex` or `image`.
    pub family: &'static str,
    /// Preprocessing: `+` needed, `≪` a small mesh approximation, `-` none.
    pub p: &'static str,
    /// Inter-object occlusion, self-occlusion, deformable meshes: `+` or `-`.
    pub i: &'static str,
    pub s: &'static str,
    pub d: &'static str,
}

/// The problem size a method's cost is measured against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scaling {
    /// Vertices of a self-occluding mesh (simplified to several sizes).
    Vertices,
    /// Directions of a sphere sampling, set through parameter `param`: `(value, directions)`.
    Directions {
        param: &'static str,
        counts: &'static [(u32, u32)],
    },
    /// Occluding objects and, separately, receivers of a scene of rigid objects.
    ObjectsAndReceivers,
    /// Pixels of a camera view.
    Pixels,
}

/// A named set of parameter values, `name=value,...`.
#[derive(Debug, Clone, Copy)]
pub struct Preset {
    pub name: &'static str,
    pub params: &'static str,
    /// Whether `aokit compare` runs it by default.
    pub compare: bool,
}

impl MethodInfo {
    /// Whether the method takes parameter `name`.
    pub fn declares(&self, name: &str) -> bool {
        self.params.iter().any(|p| p.name == name)
    }

    /// The preset `name`, or an error listing the known ones.
    pub fn preset(&self, name: &str) -> Result<Params> {
        let p = self
            .presets
            .iter()
            .find(|p| p.name == name)
            .ok_or_else(|| {
                let known: Vec<_> = self.presets.iter().map(|p| p.name).collect();
                Error::parameter(format!(
                    "unknown preset '{name}' for method '{}' (known: {})",
                    self.name,
                    known.join(", ")
                ))
            })?;
        Params::parse_list(p.params)
    }
}

/// One parameter a method accepts, as its [`settings!`](crate::settings!) block declares it.
#[derive(Debug, Clone, Copy)]
pub struct ParamSpec {
    pub name: &'static str,
    pub default: &'static str,
    pub help: &'static str,
    /// The unit of the value (empty where it has none).
    pub unit: &'static str,
    /// The valid values, as a phrase ("in 1..=16", "positive"; empty: any the type parses).
    pub valid: &'static str,
    /// The condition under which the setting has an effect (empty: always).
    pub applies: &'static str,
}

impl ParamSpec {
    /// The unit, the valid values and the condition, as `aokit methods` lists them after the
    /// help (` [rays; in 1..=16777216]`; empty when the setting has none).
    pub fn qualifiers(&self) -> String {
        let applies = (!self.applies.is_empty()).then(|| format!("only with {}", self.applies));
        let parts: Vec<&str> = [self.unit, self.valid]
            .into_iter()
            .filter(|s| !s.is_empty())
            .chain(applies.as_deref())
            .collect();
        if parts.is_empty() {
            String::new()
        } else {
            format!(" [{}]", parts.join("; "))
        }
    }
}

/// What a method produced for a set of receivers.
#[derive(Debug, Clone, Default)]
pub struct AoOutput {
    /// Visibility per receiver: 1 = fully open, 0 = fully blocked. Never NaN.
    pub visibility: Vec<f32>,
    /// Standard error of each value, for Monte Carlo methods.
    pub std_error: Option<Vec<f32>>,
    /// Average unoccluded direction per receiver (unit, or zero where undefined).
    pub bent_normals: Option<Vec<Vec3>>,
    /// For pixels: whether the pixel's primary ray hit the scene.
    pub covered: Option<Vec<bool>>,
    /// Rays traced (primary rays included), for throughput figures.
    pub rays: u64,
    /// Per receiver, the transfer vector of eq. 12 in SH bands 0–2 (see [`crate::sh`]), for
    /// methods that compute it when asked.
    pub sh_transfer: Option<Vec<crate::sh::Sh9>>,
    /// Per receiver, linear RGB radiance of a white Lambertian surface lit by the environment
    /// map the method was given (`environment=FILE`).
    pub radiance: Option<Vec<Vec3>>,
}

/// Reports progress in receivers done; called from worker threads.
pub type Progress<'a> = &'a (dyn Fn(u64) + Sync);

/// A progress sink that ignores everything.
pub fn no_progress(_: u64) {}

/// The interface every AO technique implements: its description, its settings, and the
/// preparation of a scene into a [`PreparedAo`] that answers for receivers.
///
/// Preparation is a separate object so that evaluation cannot come before it: the prepared
/// state owns what it precomputed and its scratch buffers, and [`PreparedAo::evaluate`] takes
/// it mutably (no locks, no copies per call).
pub trait AoMethod: Send + Sync {
    fn info(&self) -> &'static MethodInfo;
    /// The effective parameters, defaults filled in (for reports).
    fn params(&self) -> BTreeMap<String, String>;
    /// Precomputes whatever the method needs for `scene` (the scene's world mesh and BVH are
    /// shared, [`Scene::world`] and [`Scene::bvh`], not copied).
    fn prepare(&self, scene: &Scene) -> Result<Box<dyn PreparedAo>>;
    /// For methods that precompute per rigid occluder (fields, grid): that data for `mesh`
    /// (in its own frame) as a file, which scene files can name under `precomputed`.
    fn occluder_file(&self, mesh: &Mesh) -> Result<Option<crate::precomputed::OccluderFile>> {
        let _ = mesh;
        Ok(None)
    }
}

/// A method prepared for a scene.
pub trait PreparedAo: Send {
    /// Computes visibility at `receivers`.
    fn evaluate(&mut self, receivers: &Receivers, progress: Progress) -> Result<AoOutput>;
    /// Bytes of precomputed data held.
    fn memory_bytes(&self) -> usize;
    /// Which of the scene's shared structures the preparation reads: every method reads the
    /// world mesh; the reference also the BVH. Comparisons add their build time
    /// ([`Scene::shared_seconds`]) to the method's own, so a method's cost does not depend on
    /// which method happened to build them first.
    fn shared_use(&self) -> crate::scene::SharedUse {
        crate::scene::SharedUse {
            world: true,
            bvh: false,
        }
    }
    /// Takes another frame of the same scene (objects moved rigidly, a character posed): the
    /// object-space methods keep every occluder's precomputed data whose mesh is unchanged and
    /// only take the new transforms; the others prepare the frame afresh.
    fn next_frame(&mut self, scene: &Scene) -> Result<()>;
}

/// A method carried through the frames of an animation: prepared on the first frame, and
/// moved on ([`PreparedAo::next_frame`]) to each later one, so what survives a motion is
/// computed once.
pub struct FrameSequence<'m> {
    method: &'m dyn AoMethod,
    prepared: Option<Box<dyn PreparedAo>>,
}

impl<'m> FrameSequence<'m> {
    pub fn new(method: &'m dyn AoMethod) -> Self {
        FrameSequence {
            method,
            prepared: None,
        }
    }

    pub fn method(&self) -> &'m dyn AoMethod {
        self.method
    }

    /// The method prepared for `scene`, the next frame.
    pub fn frame(&mut self, scene: &Scene) -> Result<&mut dyn PreparedAo> {
        let prepared = match self.prepared.take() {
            None => self.method.prepare(scene)?,
            Some(mut p) => {
                p.next_frame(scene)?;
                p
            }
        };
        Ok(self.prepared.insert(prepared).as_mut())
    }
}

impl From<BTreeMap<String, String>> for Params {
    fn from(map: BTreeMap<String, String>) -> Self {
        Params(map)
    }
}

/// Named parameter values as given by a user (`name=value`), checked against [`ParamSpec`]s.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Params(BTreeMap<String, String>);

impl Params {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn with(mut self, name: &str, value: impl ToString) -> Self {
        self.0.insert(name.to_string(), value.to_string());
        self
    }

    /// Parses `a=1,b=2` (as on the command line).
    pub fn parse_list(s: &str) -> Result<Params> {
        let mut p = Params::new();
        for item in s.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (k, v) = item
                .split_once('=')
                .ok_or_else(|| Error::parameter(format!("'{item}' is not name=value")))?;
            // A name given twice is refused rather than resolved to one of its values: which
            // one the user meant is not for the parser to guess.
            if p.0
                .insert(k.trim().to_string(), v.trim().to_string())
                .is_some()
            {
                return Err(Error::parameter(format!(
                    "parameter '{}' is given twice",
                    k.trim()
                )));
            }
        }
        Ok(p)
    }

    /// Rejects names that `specs` does not declare.
    pub fn check_names(&self, method: &str, specs: &[ParamSpec]) -> Result<()> {
        for k in self.0.keys() {
            if !specs.iter().any(|s| s.name == k) {
                let known: Vec<_> = specs.iter().map(|s| s.name).collect();
                return Err(Error::parameter(format!(
                    "unknown parameter '{k}' for method '{method}' (known: {})",
                    known.join(", ")
                )));
            }
        }
        Ok(())
    }

    /// The value given for `name`, if any (no default filled in).
    pub fn given(&self, name: &str) -> Option<&str> {
        self.0.get(name).map(String::as_str)
    }

    /// Sets `name` to `value`, replacing what was given.
    pub fn set(&mut self, name: &str, value: impl ToString) {
        self.0.insert(name.to_string(), value.to_string());
    }

    /// Takes every value of `other`, which wins where both give one.
    pub fn extend(&mut self, other: &Params) {
        self.0
            .extend(other.0.iter().map(|(k, v)| (k.clone(), v.clone())));
    }

    /// Removes `name`, returning its value.
    pub fn take(&mut self, name: &str) -> Option<String> {
        self.0.remove(name)
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The values given, by name.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &str)> {
        self.0.iter().map(|(k, v)| (k.as_str(), v.as_str()))
    }

    /// The values given, by name, as a map (for JSON).
    pub fn to_map(&self) -> BTreeMap<String, String> {
        self.0.clone()
    }
}
