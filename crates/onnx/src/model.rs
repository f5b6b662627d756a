//! One ONNX Runtime session per model, created once, with f32 inputs in reused buffers.

use crate::{ExecutionProvider, Runtime};
use ort::session::Session;
use ort::value::{Tensor, ValueType};
use shm_types::FEATURE_DIM;
use std::path::{Path, PathBuf};

/// Session options.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelOptions {
    /// Execution provider: `cpu`, `cuda` or `tensorrt` (config key `execution_provider`;
    /// `provider` is read as an older spelling). A GPU provider that the loaded library lacks,
    /// or whose registration fails, is an error naming the provider and the library, unless
    /// `execution_provider_fallback` is set.
    #[serde(alias = "provider")]
    pub execution_provider: ExecutionProvider,
    /// Run on the CPU (with a warning) when `execution_provider` is not available, instead of
    /// refusing to start. Default false: never a silent fallback.
    pub execution_provider_fallback: bool,
    /// Intra-op threads (0 = ONNX Runtime's default).
    pub intra_threads: usize,
}

impl Default for ModelOptions {
    fn default() -> Self {
        Self {
            execution_provider: ExecutionProvider::Cpu,
            execution_provider_fallback: false,
            intra_threads: 1,
        }
    }
}

impl ModelOptions {
    /// Options for `provider` (no fallback, one intra-op thread).
    pub fn with_provider(provider: ExecutionProvider, fallback: bool) -> Self {
        Self {
            execution_provider: provider,
            execution_provider_fallback: fallback,
            ..Self::default()
        }
    }
}

/// Errors of loading or running a model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The model file does not exist.
    #[error("ONNX model {0} does not exist")]
    MissingFile(PathBuf),
    /// The execution provider is not in the loaded ONNX Runtime.
    #[error(
        "execution provider `{provider}` is not available in the loaded ONNX Runtime {library} \
         (available: {available}); use a build with it, or set execution_provider_fallback = true \
         to run on the CPU"
    )]
    ProviderUnavailable {
        /// Requested provider (ONNX Runtime name).
        provider: &'static str,
        /// The library.
        library: PathBuf,
        /// Available providers, comma-separated.
        available: String,
    },
    /// The execution provider is in the library but could not be registered (no device, its
    /// CUDA/TensorRT libraries missing).
    #[error(
        "execution provider `{provider}` of ONNX Runtime {library} failed for model {model}: {reason} \
         (set execution_provider_fallback = true to run on the CPU instead)"
    )]
    ProviderFailed {
        /// Requested provider (ONNX Runtime name).
        provider: &'static str,
        /// The library.
        library: PathBuf,
        /// The model.
        model: PathBuf,
        /// ONNX Runtime's message.
        reason: String,
    },
    /// ONNX Runtime failed (session creation or a run).
    #[error("ONNX Runtime, model {model}: {what}: {reason}")]
    Ort {
        /// The model.
        model: PathBuf,
        /// The operation.
        what: &'static str,
        /// ONNX Runtime's message.
        reason: String,
    },
    /// The model's inputs/outputs are not what the caller needs.
    #[error("ONNX model {model}: {reason}")]
    Signature {
        /// The model.
        model: PathBuf,
        /// What does not match.
        reason: String,
    },
}

/// Name, element type and shape (−1 = dynamic) of a model input or output.
#[derive(Debug, Clone, PartialEq)]
pub struct TensorInfo {
    /// Name.
    pub name: String,
    /// Shape; −1 for dynamic dimensions; empty for non-tensors.
    pub shape: Vec<i64>,
    /// True for f32 tensors.
    pub is_f32: bool,
    /// True for f16 tensors.
    pub is_f16: bool,
}

fn info(name: &str, t: &ValueType) -> TensorInfo {
    TensorInfo {
        name: name.to_string(),
        shape: t.tensor_shape().map(|s| s.to_vec()).unwrap_or_default(),
        is_f32: t.tensor_type() == Some(ort::value::TensorElementType::Float32),
        is_f16: t.tensor_type() == Some(ort::value::TensorElementType::Float16),
    }
}

/// A loaded model: one session, created once.
#[derive(Debug)]
pub struct Model {
    pub(crate) session: Session,
    path: PathBuf,
    inputs: Vec<TensorInfo>,
    outputs: Vec<TensorInfo>,
    provider: ExecutionProvider,
}

impl Model {
    /// Creates the session for `path` with the requested provider.
    pub fn load(rt: &Runtime, path: &Path, opts: &ModelOptions) -> Result<Self, ModelError> {
        if !path.is_file() {
            return Err(ModelError::MissingFile(path.to_path_buf()));
        }
        let ort_err = |what: &'static str| {
            let model = path.to_path_buf();
            move |e: ort::Error| ModelError::Ort {
                model,
                what,
                reason: e.to_string(),
            }
        };
        let mut provider = opts.execution_provider;
        if provider != ExecutionProvider::Cpu && !rt.provider_available(provider) {
            let available = rt.available_providers().join(", ");
            if !opts.execution_provider_fallback {
                return Err(ModelError::ProviderUnavailable {
                    provider: provider.ort_name(),
                    library: rt.library_path().to_path_buf(),
                    available,
                });
            }
            tracing::warn!(
                model = %path.display(),
                provider = provider.ort_name(),
                library = %rt.library_path().display(),
                %available,
                "execution provider not available in the loaded ONNX Runtime: running on the CPU \
                 (execution_provider_fallback = true)"
            );
            provider = ExecutionProvider::Cpu;
        }
        let builder = || -> Result<_, ModelError> {
            let mut b = Session::builder(rt.environment()).map_err(ort_err("session builder"))?;
            if opts.intra_threads > 0 {
                b = b
                    .with_intra_threads(opts.intra_threads)
                    .map_err(|e| ort_err("intra threads")(e.into()))?;
            }
            Ok(b)
        };
        let mut b = builder()?;
        let eps = match provider {
            ExecutionProvider::Cpu => Vec::new(),
            ExecutionProvider::Cuda => vec![ort::ep::CUDA::default().build().error_on_failure()],
            ExecutionProvider::Tensorrt => {
                vec![ort::ep::TensorRT::default().build().error_on_failure()]
            }
        };
        if !eps.is_empty() {
            match b.with_execution_providers(eps) {
                Ok(with) => b = with,
                // Compiled in but unusable here (no GPU, missing CUDA/TensorRT libraries).
                Err(e) if opts.execution_provider_fallback => {
                    tracing::warn!(
                        model = %path.display(),
                        provider = provider.ort_name(),
                        error = %e,
                        "registering the execution provider failed: running on the CPU \
                         (execution_provider_fallback = true)"
                    );
                    provider = ExecutionProvider::Cpu;
                    b = builder()?;
                }
                Err(e) => {
                    return Err(ModelError::ProviderFailed {
                        provider: provider.ort_name(),
                        library: rt.library_path().to_path_buf(),
                        model: path.to_path_buf(),
                        reason: e.to_string(),
                    });
                }
            }
        }
        let session = b
            .commit_from_file(path)
            .map_err(ort_err("creating the session"))?;
        let inputs = session
            .inputs()
            .iter()
            .map(|o| info(o.name(), o.dtype()))
            .collect();
        let outputs = session
            .outputs()
            .iter()
            .map(|o| info(o.name(), o.dtype()))
            .collect();
        tracing::info!(model = %path.display(), provider = provider.ort_name(), ?inputs, ?outputs, "ONNX model loaded");
        Ok(Self {
            session,
            path: path.to_path_buf(),
            inputs,
            outputs,
            provider,
        })
    }

    /// The model file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Inputs.
    pub fn inputs(&self) -> &[TensorInfo] {
        &self.inputs
    }

    /// Outputs.
    pub fn outputs(&self) -> &[TensorInfo] {
        &self.outputs
    }

    /// The provider the session runs on (the CPU after a fallback).
    pub fn provider(&self) -> ExecutionProvider {
        self.provider
    }

    pub(crate) fn err(&self, what: &'static str, e: ort::Error) -> ModelError {
        ModelError::Ort {
            model: self.path.clone(),
            what,
            reason: e.to_string(),
        }
    }

    pub(crate) fn sig(&self, reason: String) -> ModelError {
        ModelError::Signature {
            model: self.path.clone(),
            reason,
        }
    }

    /// Runs the model on named f32 inputs `(name, shape, data)` and copies output `output` into
    /// `out` (reused; resized to the output's length). Returns the output shape. Creates the
    /// input tensors per call (a copy of the inputs): meant for small inputs such as feature pairs.
    pub fn run_f32(
        &mut self,
        inputs: &[(&str, &[usize], &[f32])],
        output: &str,
        out: &mut Vec<f32>,
    ) -> Result<Vec<usize>, ModelError> {
        let mut values = Vec::with_capacity(inputs.len());
        for (name, shape, data) in inputs {
            let n: usize = shape.iter().product();
            if n != data.len() {
                return Err(self.sig(format!(
                    "input `{name}`: shape {shape:?} needs {n} values, got {}",
                    data.len()
                )));
            }
            let t = Tensor::from_array((shape.to_vec(), data.to_vec().into_boxed_slice()))
                .map_err(|e| self.err("creating an input tensor", e))?;
            values.push((
                std::borrow::Cow::Borrowed(*name),
                ort::session::SessionInputValue::from(t),
            ));
        }
        if !self.outputs.iter().any(|o| o.name == output) {
            return Err(self.sig(format!(
                "no output named `{output}` (outputs: {})",
                self.outputs
                    .iter()
                    .map(|o| o.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        let path = self.path.clone();
        let res = self.session.run(values).map_err(|e| ModelError::Ort {
            model: path.clone(),
            what: "run",
            reason: e.to_string(),
        })?;
        let Some(v) = res.get(output) else {
            return Err(ModelError::Signature {
                model: path,
                reason: format!("run returned no output `{output}`"),
            });
        };
        let (shape, data) = v.try_extract_tensor::<f32>().map_err(|e| ModelError::Ort {
            model: path.clone(),
            what: "reading the output",
            reason: e.to_string(),
        })?;
        out.clear();
        out.extend_from_slice(data);
        Ok(shape.iter().map(|&d| d.max(0) as usize).collect())
    }
}

impl Model {
    /// Runs the model on two named f32 inputs `(name, shape, data)` read in place from the
    /// caller's buffers (tensor views: nothing is copied, nothing of rcmot's allocated; ONNX
    /// Runtime allocates its output) and copies output `output` into the front of `out`.
    /// Returns the output's length (values beyond `out.len()` are dropped). For per-frame
    /// batches such as the CFD branches' crops.
    pub fn run2_f32_views(
        &mut self,
        a: (&str, &[usize], &[f32]),
        b: (&str, &[usize], &[f32]),
        output: &str,
        out: &mut [f32],
    ) -> Result<usize, ModelError> {
        let Self { session, path, .. } = self;
        let ort_err = |what: &'static str, e: ort::Error| ModelError::Ort {
            model: path.clone(),
            what,
            reason: e.to_string(),
        };
        for (name, shape, data) in [a, b] {
            let n: usize = shape.iter().product();
            if n != data.len() {
                return Err(ModelError::Signature {
                    model: path.clone(),
                    reason: format!(
                        "input `{name}`: shape {shape:?} needs {n} values, got {}",
                        data.len()
                    ),
                });
            }
        }
        let ta = ort::value::TensorRef::from_array_view((a.1, a.2))
            .map_err(|e| ort_err("creating an input view", e))?;
        let tb = ort::value::TensorRef::from_array_view((b.1, b.2))
            .map_err(|e| ort_err("creating an input view", e))?;
        let res = session
            .run(ort::inputs![a.0 => ta, b.0 => tb])
            .map_err(|e| ort_err("run", e))?;
        let Some(v) = res.get(output) else {
            return Err(ModelError::Signature {
                model: path.clone(),
                reason: format!("run returned no output `{output}`"),
            });
        };
        let (_, data) = v
            .try_extract_tensor::<f32>()
            .map_err(|e| ort_err("reading the output", e))?;
        let n = data.len().min(out.len());
        out[..n].copy_from_slice(&data[..n]);
        Ok(data.len())
    }

    /// The declared shape of the f32 input `name`, checked against `[N, trailing…]`: the first
    /// (batch) dimension is free, and so is each trailing one given as `None`. A missing input,
    /// another element type or another shape is a [`ModelError::Signature`] naming the model,
    /// the input and the expected layout.
    pub fn f32_input_shape(
        &self,
        name: &str,
        trailing: &[Option<i64>],
    ) -> Result<Vec<i64>, ModelError> {
        let Some(i) = self.inputs.iter().find(|i| i.name == name) else {
            let names: Vec<&str> = self.inputs.iter().map(|i| i.name.as_str()).collect();
            return Err(self.sig(format!(
                "needs an input named `{name}` (inputs: {})",
                names.join(", ")
            )));
        };
        let fits = i.shape.len() == trailing.len() + 1
            && i.shape[1..]
                .iter()
                .zip(trailing)
                .all(|(&d, want)| want.map_or(d > 0, |w| d == w));
        if !i.is_f32 || !fits {
            let expected: Vec<String> = trailing
                .iter()
                .enumerate()
                .map(|(k, d)| d.map_or_else(|| format!("D{k}"), |d| d.to_string()))
                .collect();
            return Err(self.sig(format!(
                "input `{name}` has shape {:?}{}; expected f32 [N, {}]",
                i.shape,
                if i.is_f32 { "" } else { " (not f32)" },
                expected.join(", ")
            )));
        }
        Ok(i.shape.clone())
    }

    /// Checks that the model has an output `name` whose last dimension is `last`.
    pub fn check_output_last_dim(&self, name: &str, last: i64) -> Result<(), ModelError> {
        match self.outputs.iter().find(|o| o.name == name) {
            Some(o) if o.shape.last() == Some(&last) => Ok(()),
            Some(o) => Err(self.sig(format!(
                "output `{name}` has shape {:?}; expected [N, {last}]",
                o.shape
            ))),
            None => Err(self.sig(format!("needs an output named `{name}`"))),
        }
    }
}

/// Writes row `k` of a batched model output `out` (rows of `row.len()` values) into the `k`-th
/// of `rows`, non-finite values as 0; every row is zeroed when `ok` is false (a failed run) or
/// `out` is too short for it. For the per-detection embeddings of the CFD branches.
pub fn scatter_rows<'a>(out: &[f32], ok: bool, rows: impl Iterator<Item = &'a mut [f32]>) {
    for (k, row) in rows.enumerate() {
        let len = row.len();
        match out.get(k * len..(k + 1) * len) {
            Some(src) if ok => {
                for (d, x) in row.iter_mut().zip(src) {
                    *d = if x.is_finite() { *x } else { 0.0 };
                }
            }
            _ => row.fill(0.0),
        }
    }
}

/// An image feature extractor: input `[1, 3, H, W]` (RGB in [0, 1]), output with 128 values.
/// The crop of a detection box is resized (bilinear) into a reused input tensor.
#[derive(Debug)]
pub struct FeatureModel {
    model: Model,
    input: Tensor<f32>,
    input_name: String,
    output_name: String,
    w: usize,
    h: usize,
}

/// `(height, width)` of a feature model input of declared shape `shape`: f32 `[1, 3, H, W]`
/// with static `H, W ≤ MAX_INPUT_EDGE` (the input tensor is allocated from it).
pub fn feature_input_dims(shape: &[i64]) -> Result<(usize, usize), String> {
    let edge = crate::yolo::MAX_INPUT_EDGE as i64;
    if shape.len() != 4 || shape[1] != 3 || shape[2] <= 0 || shape[3] <= 0 {
        return Err(format!(
            "has shape {shape:?}; expected f32 [1, 3, H, W] with static H and W"
        ));
    }
    if shape[2] > edge || shape[3] > edge {
        return Err(format!("has shape {shape:?}; H and W must be ≤ {edge}"));
    }
    Ok((shape[2] as usize, shape[3] as usize))
}

/// Number of values of a declared output shape (dynamic dimensions count as 1); `None` when
/// the product overflows.
pub fn feature_output_values(shape: &[i64]) -> Option<usize> {
    shape.iter().try_fold(1usize, |acc, &d| {
        acc.checked_mul(usize::try_from(d.max(1)).ok()?)
    })
}

impl FeatureModel {
    /// Loads the model and checks its signature (`[1,3,H,W]` with static H, W → 128 values).
    pub fn load(rt: &Runtime, path: &Path, opts: &ModelOptions) -> Result<Self, ModelError> {
        let model = Model::load(rt, path, opts)?;
        let (Some(inp), Some(outp)) = (model.inputs.first(), model.outputs.first()) else {
            return Err(model.sig("needs one input and one output".into()));
        };
        let dims = if inp.is_f32 {
            feature_input_dims(&inp.shape)
        } else {
            Err(format!("is not f32 (shape {:?})", inp.shape))
        };
        let (h, w) = dims.map_err(|e| model.sig(format!("input `{}` {e}", inp.name)))?;
        if feature_output_values(&outp.shape) != Some(FEATURE_DIM) {
            return Err(model.sig(format!(
                "output `{}` has shape {:?}; expected {FEATURE_DIM} values",
                outp.name, outp.shape
            )));
        }
        let input =
            Tensor::from_array(([1usize, 3, h, w], vec![0f32; 3 * h * w].into_boxed_slice()))
                .map_err(|e| model.err("allocating the input", e))?;
        Ok(Self {
            input_name: inp.name.clone(),
            output_name: outp.name.clone(),
            model,
            input,
            w,
            h,
        })
    }

    /// Feature of the box `[u0, v0, u1, v1]` of an RGB8 image `w × h` (L2-normalised).
    pub fn extract_rgb8(
        &mut self,
        img: &[u8],
        w: usize,
        h: usize,
        bbox: [f32; 4],
        out: &mut [f32; FEATURE_DIM],
    ) -> Result<(), ModelError> {
        if img.len() < w * h * 3 || w == 0 || h == 0 {
            return Err(self.model.sig(format!(
                "image buffer of {} bytes is too small for {w}×{h} RGB",
                img.len()
            )));
        }
        let (tw, th) = (self.w, self.h);
        let (_, data) = self.input.extract_tensor_mut();
        let u0 = bbox[0].clamp(0.0, w as f32 - 1.0);
        let v0 = bbox[1].clamp(0.0, h as f32 - 1.0);
        let u1 = bbox[2].clamp(u0, w as f32 - 1.0);
        let v1 = bbox[3].clamp(v0, h as f32 - 1.0);
        for y in 0..th {
            let sv = v0 + (v1 - v0) * (y as f32 + 0.5) / th as f32;
            for x in 0..tw {
                let su = u0 + (u1 - u0) * (x as f32 + 0.5) / tw as f32;
                let px = crate::yolo::bilinear_rgb8(img, w, h, su, sv);
                for (c, v) in px.iter().enumerate() {
                    data[(c * th + y) * tw + x] = *v;
                }
            }
        }
        let path = self.model.path.clone();
        let res = self
            .model
            .session
            .run(ort::inputs![self.input_name.as_str() => &self.input])
            .map_err(|e| ModelError::Ort {
                model: path.clone(),
                what: "run",
                reason: e.to_string(),
            })?;
        let Some(v) = res.get(&self.output_name) else {
            return Err(ModelError::Signature {
                model: path,
                reason: "run returned no output".into(),
            });
        };
        let (_, f) = v.try_extract_tensor::<f32>().map_err(|e| ModelError::Ort {
            model: path.clone(),
            what: "reading the output",
            reason: e.to_string(),
        })?;
        let norm = f.iter().map(|x| x * x).sum::<f32>().sqrt();
        for (o, x) in out.iter_mut().zip(f) {
            *o = if norm > 0.0 && x.is_finite() {
                x / norm
            } else {
                0.0
            };
        }
        Ok(())
    }
}
