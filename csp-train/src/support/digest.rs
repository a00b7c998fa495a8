//! SHA-256 digests, for two questions a file alone cannot answer: are these the bytes that were
//! written (the tensor digest every safetensors file of a run carries, see
//! [`crate::nets::params::HostTensors::save`]), and is this the model a context file was collected
//! with (the model file's digest in `ctx.json`, see [`crate::inference::context`]).

use anyhow::{Context, Result};
use sha2::{Digest, Sha256};
use std::path::Path;

/// Lower-case hex of `bytes`' SHA-256.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// Lower-case hex of the SHA-256 of the file at `path`.
pub fn file_sha256(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(sha256_hex(&bytes))
}

/// The digest of named tensors, independent of how a file lays them out: for each tensor in
/// name order, the name, the shape and the little-endian f32 bytes, each length-prefixed so that
/// no two different sets of tensors hash the same sequence of bytes.
pub fn tensors_sha256<'a>(
    tensors: impl IntoIterator<Item = (&'a str, &'a [usize], &'a [u8])>,
) -> String {
    let mut sorted: Vec<_> = tensors.into_iter().collect();
    sorted.sort_by(|a, b| a.0.cmp(b.0));
    let mut h = Sha256::new();
    let len = |h: &mut Sha256, n: usize| h.update((n as u64).to_le_bytes());
    for (name, shape, data) in sorted {
        len(&mut h, name.len());
        h.update(name.as_bytes());
        len(&mut h, shape.len());
        for &d in shape {
            len(&mut h, d);
        }
        len(&mut h, data.len());
        h.update(data);
    }
    hex(&h.finalize())
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_digest_and_layout_independence() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        let (a, b) = ([1u8, 2, 3, 4], [5u8, 6, 7, 8]);
        let one = tensors_sha256([("a", &[1][..], &a[..]), ("b", &[1][..], &b[..])]);
        let other_order = tensors_sha256([("b", &[1][..], &b[..]), ("a", &[1][..], &a[..])]);
        assert_eq!(one, other_order);
        let swapped = tensors_sha256([("a", &[1][..], &b[..]), ("b", &[1][..], &a[..])]);
        assert_ne!(one, swapped);
        let reshaped = tensors_sha256([("a", &[1, 1][..], &a[..]), ("b", &[1][..], &b[..])]);
        assert_ne!(one, reshaped);
    }
}
