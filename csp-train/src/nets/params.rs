//! Named trainable parameters: creation from our own seeded RNG, and safetensors files.
//!
//! Every network keeps its [`Var`]s in one [`ParamStore`] under a dotted name
//! (`critic.q1.l0.w`, `actor.gen.weights.l2.b`, ...). Names, not positions, pair a network with
//! its target copy, an optimizer's moments with their parameter, and a checkpoint's tensors with
//! the model being restored, so reordering code can never silently swap two parameters.
//!
//! Initial values are drawn on the host from a [`ChaCha8Rng`] and uploaded, never from the
//! device's own RNG: the same seed gives the same network on every device and thread count.

use anyhow::{Context, Result, bail};
use candle_core::{DType, Device, Tensor, Var};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// Named parameters on one device.
#[derive(Debug)]
pub struct ParamStore {
    device: Device,
    vars: BTreeMap<String, Var>,
}

impl ParamStore {
    pub fn new(device: &Device) -> Self {
        Self {
            device: device.clone(),
            vars: BTreeMap::new(),
        }
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// A new parameter with values uniform in `[-bound, bound]`.
    pub fn uniform(
        &mut self,
        name: &str,
        shape: &[usize],
        bound: f64,
        rng: &mut ChaCha8Rng,
    ) -> Result<Var> {
        let n: usize = shape.iter().product();
        let b = bound as f32;
        let data: Vec<f32> = (0..n).map(|_| rng.random_range(-b..=b)).collect();
        self.insert(name, Tensor::from_vec(data, shape, &self.device)?)
    }

    /// A new parameter with every value equal to `value`.
    pub fn constant(&mut self, name: &str, shape: &[usize], value: f64) -> Result<Var> {
        let t = Tensor::full(value as f32, shape, &self.device)?;
        self.insert(name, t)
    }

    fn insert(&mut self, name: &str, t: Tensor) -> Result<Var> {
        if self.vars.contains_key(name) {
            bail!("parameter `{name}` defined twice");
        }
        let v = Var::from_tensor(&t)?;
        self.vars.insert(name.to_string(), v.clone());
        Ok(v)
    }

    pub fn get(&self, name: &str) -> Option<&Var> {
        self.vars.get(name)
    }

    /// All parameters, sorted by name.
    pub fn iter(&self) -> impl Iterator<Item = (&String, &Var)> {
        self.vars.iter()
    }

    /// The parameters whose names start with `prefix`, sorted by name.
    pub fn with_prefix(&self, prefix: &str) -> Vec<(String, Var)> {
        self.vars
            .iter()
            .filter(|(k, _)| k.starts_with(prefix))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect()
    }

    /// Number of scalar parameters under `prefix`.
    pub fn count(&self, prefix: &str) -> usize {
        self.with_prefix(prefix)
            .iter()
            .map(|(_, v)| v.elem_count())
            .sum()
    }

    /// Copies values from `tensors` into the parameters named in it that start with `prefix`.
    /// Every parameter under `prefix` must be present with the right shape.
    pub fn load_prefix(&self, tensors: &HostTensors, prefix: &str, origin: &str) -> Result<()> {
        for (name, var) in self.vars.iter().filter(|(k, _)| k.starts_with(prefix)) {
            let (shape, data) = tensors.get(name).with_context(|| {
                format!("{origin}: tensor `{name}` is missing (is this a checkpoint of the same kind of run?)")
            })?;
            if shape.as_slice() != var.dims() {
                bail!(
                    "{origin}: tensor `{name}` has shape {shape:?}, the model expects {:?}",
                    var.dims()
                );
            }
            var.set(&Tensor::from_slice(data, shape.as_slice(), &self.device)?)?;
        }
        Ok(())
    }

    /// Host copies of the parameters under `prefix`.
    pub fn to_host(&self, prefix: &str) -> Result<HostTensors> {
        let mut out = HostTensors::default();
        for (name, var) in self.vars.iter().filter(|(k, _)| k.starts_with(prefix)) {
            out.insert(name, var.as_tensor())?;
        }
        Ok(out)
    }
}

/// The metadata key of the digest [`HostTensors::save`] writes and [`HostTensors::load`] checks:
/// [`crate::support::digest::tensors_sha256`] of the tensors. A safetensors header says where each
/// tensor's bytes are but not what they should be, so without it a flipped bit in the weights
/// loads silently and exports a different formula.
pub const TENSOR_DIGEST_KEY: &str = "tensor_sha256";

/// Tensors copied to the host, by name: what checkpoints are made of.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct HostTensors {
    map: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
}

impl HostTensors {
    pub fn insert(&mut self, name: &str, t: &Tensor) -> Result<()> {
        let data = t
            .to_dtype(DType::F32)?
            .flatten_all()?
            .to_vec1::<f32>()
            .with_context(|| format!("copying `{name}` to the host"))?;
        self.map.insert(name.to_string(), (t.dims().to_vec(), data));
        Ok(())
    }

    pub fn insert_raw(&mut self, name: &str, shape: Vec<usize>, data: Vec<f32>) {
        self.map.insert(name.to_string(), (shape, data));
    }

    pub fn get(&self, name: &str) -> Option<&(Vec<usize>, Vec<f32>)> {
        self.map.get(name)
    }

    pub fn names(&self) -> impl Iterator<Item = &String> {
        self.map.keys()
    }

    pub fn extend(&mut self, other: HostTensors) {
        self.map.extend(other.map);
    }

    /// Writes a safetensors file atomically (temporary file + rename) with string metadata and
    /// the tensors' digest ([`TENSOR_DIGEST_KEY`], replacing any the caller passed).
    pub fn save(&self, path: &Path, metadata: &BTreeMap<String, String>) -> Result<()> {
        let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = self
            .map
            .iter()
            .map(|(k, (shape, data))| {
                let b: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
                (k.clone(), shape.clone(), b)
            })
            .collect();
        let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = bytes
            .iter()
            .map(|(k, shape, b)| {
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), b)
                    .map(|v| (k.clone(), v))
                    .map_err(|e| anyhow::anyhow!("tensor `{k}`: {e}"))
            })
            .collect::<Result<_>>()?;
        let mut meta: HashMap<String, String> = metadata.clone().into_iter().collect();
        let digest = crate::support::digest::tensors_sha256(
            bytes
                .iter()
                .map(|(k, shape, b)| (k.as_str(), shape.as_slice(), b.as_slice())),
        );
        meta.insert(TENSOR_DIGEST_KEY.into(), digest);
        let data = safetensors::tensor::serialize(views, Some(meta))
            .map_err(|e| anyhow::anyhow!("serialising {}: {e}", path.display()))?;
        crate::support::fsutil::write_atomic(path, &data)
    }

    /// Reads a safetensors file written by [`HostTensors::save`]; returns it and its metadata
    /// (without the digest). The tensors must match the file's digest when it has one; files
    /// written before digests existed have none and load as they are.
    pub fn load(path: &Path) -> Result<(HostTensors, BTreeMap<String, String>)> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes)
            .map_err(|e| anyhow::anyhow!("{}: not a safetensors file: {e}", path.display()))?;
        let st = safetensors::SafeTensors::deserialize(&bytes)
            .map_err(|e| anyhow::anyhow!("{}: not a safetensors file: {e}", path.display()))?;
        let mut meta: BTreeMap<String, String> = meta
            .metadata()
            .clone()
            .unwrap_or_default()
            .into_iter()
            .collect();
        let tensors = st.tensors();
        if let Some(want) = meta.remove(TENSOR_DIGEST_KEY) {
            let got = crate::support::digest::tensors_sha256(
                tensors
                    .iter()
                    .map(|(k, v)| (k.as_str(), v.shape(), v.data())),
            );
            if got != want {
                bail!(
                    "{}: damaged file: its tensors do not match the digest written with them \
                     (metadata `{TENSOR_DIGEST_KEY}` {want}, the data gives {got})",
                    path.display()
                );
            }
        }
        let mut out = HostTensors::default();
        for (name, view) in tensors {
            if view.dtype() != safetensors::Dtype::F32 {
                bail!(
                    "{}: tensor `{name}` is {:?}, expected F32",
                    path.display(),
                    view.dtype()
                );
            }
            let data: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            out.insert_raw(&name, view.shape().to_vec(), data);
        }
        Ok((out, meta))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn same_seed_same_values_and_files_round_trip() {
        let dev = Device::Cpu;
        let mut a = ParamStore::new(&dev);
        let mut b = ParamStore::new(&dev);
        let mut ra = ChaCha8Rng::seed_from_u64(3);
        let mut rb = ChaCha8Rng::seed_from_u64(3);
        a.uniform("x.w", &[3, 4], 0.5, &mut ra).unwrap();
        b.uniform("x.w", &[3, 4], 0.5, &mut rb).unwrap();
        a.constant("x.b", &[4], 0.1).unwrap();
        b.constant("x.b", &[4], 0.0).unwrap();
        let ha = a.to_host("x.w").unwrap();
        assert_eq!(ha, b.to_host("x.w").unwrap());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.safetensors");
        let mut meta = BTreeMap::new();
        meta.insert("k".to_string(), "v".to_string());
        a.to_host("x.").unwrap().save(&path, &meta).unwrap();
        let (loaded, m) = HostTensors::load(&path).unwrap();
        assert_eq!(m, meta);
        b.load_prefix(&loaded, "x.", "test").unwrap();
        assert_eq!(b.to_host("x.").unwrap(), a.to_host("x.").unwrap());
    }

    #[test]
    fn a_changed_tensor_byte_is_an_error_naming_the_file_and_old_files_still_load() {
        let mut t = HostTensors::default();
        t.insert_raw("a.w", vec![2, 3], (0..6).map(|i| i as f32).collect());
        t.insert_raw("b.b", vec![3], vec![0.5, -1.0, 2.0]);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.safetensors");
        t.save(&path, &BTreeMap::new()).unwrap();
        assert_eq!(HostTensors::load(&path).unwrap().0, t);
        // Flip one bit of the last tensor byte: the header (and so the shapes) stay intact.
        let mut bytes = std::fs::read(&path).unwrap();
        *bytes.last_mut().unwrap() ^= 0x01;
        std::fs::write(&path, &bytes).unwrap();
        let err = HostTensors::load(&path).unwrap_err().to_string();
        assert!(err.contains("m.safetensors: damaged file"), "{err}");
        // A file without a digest (written before digests existed) loads as it is.
        let raw: Vec<u8> = [1.5f32, -2.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![2], &raw);
        let views = vec![("c".to_string(), view.unwrap())];
        let old: HashMap<String, String> = [("k".to_string(), "v".to_string())].into();
        let old_path = dir.path().join("old.safetensors");
        std::fs::write(
            &old_path,
            safetensors::tensor::serialize(views, Some(old)).unwrap(),
        )
        .unwrap();
        let (loaded, meta) = HostTensors::load(&old_path).unwrap();
        assert_eq!(loaded.get("c"), Some(&(vec![2], vec![1.5, -2.0])));
        assert_eq!(meta.get("k").map(String::as_str), Some("v"));
    }

    #[test]
    fn loading_reports_missing_and_misshapen_tensors() {
        let dev = Device::Cpu;
        let mut a = ParamStore::new(&dev);
        a.constant("n.w", &[2, 2], 1.0).unwrap();
        let mut t = HostTensors::default();
        let err = a.load_prefix(&t, "n.", "ckpt").unwrap_err().to_string();
        assert!(err.contains("`n.w` is missing"), "{err}");
        t.insert_raw("n.w", vec![4], vec![0.0; 4]);
        let err = a.load_prefix(&t, "n.", "ckpt").unwrap_err().to_string();
        assert!(err.contains("shape [4]"), "{err}");
    }
}
