//! Named numeric arrays in safetensors files (float32, float16 and int32), with shape checks.

use std::path::Path;

use safetensors::{Dtype, SafeTensors};

use crate::error::BodyError;

/// An opened safetensors buffer with the path it came from (for messages).
pub struct TensorFile<'a> {
    st: SafeTensors<'a>,
    path: &'a Path,
}

impl<'a> TensorFile<'a> {
    /// Parses a safetensors buffer.
    ///
    /// # Errors
    /// [`BodyError`] when the header is invalid.
    pub fn parse(bytes: &'a [u8], path: &'a Path) -> Result<Self, BodyError> {
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| BodyError::format(path, "header", e.to_string()))?;
        Ok(Self { st, path })
    }

    fn view(
        &self,
        name: &str,
        shape: &[usize],
    ) -> Result<safetensors::tensor::TensorView<'_>, BodyError> {
        let v = self
            .st
            .tensor(name)
            .map_err(|_| BodyError::format(self.path, name, "missing array"))?;
        if v.shape() != shape {
            return Err(BodyError::format(
                self.path,
                name,
                format!("shape {:?}, expected {:?}", v.shape(), shape),
            ));
        }
        Ok(v)
    }

    /// The shape of an array.
    ///
    /// # Errors
    /// When the array is missing.
    pub fn shape(&self, name: &str) -> Result<Vec<usize>, BodyError> {
        Ok(self
            .st
            .tensor(name)
            .map_err(|_| BodyError::format(self.path, name, "missing array"))?
            .shape()
            .to_vec())
    }

    /// A float array (float32 or float16) of the given shape; every value must be finite.
    ///
    /// # Errors
    /// Missing array, wrong shape or dtype, non-finite values.
    pub fn f32s(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, BodyError> {
        let v = self.view(name, shape)?;
        let data = v.data();
        let out: Vec<f32> = match v.dtype() {
            Dtype::F32 => data
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
            Dtype::F16 => data
                .chunks_exact(2)
                .map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32())
                .collect(),
            other => {
                return Err(BodyError::format(
                    self.path,
                    name,
                    format!("dtype {other:?}, expected float32 or float16"),
                ));
            }
        };
        if let Some(i) = out.iter().position(|x| !x.is_finite()) {
            return Err(BodyError::format(
                self.path,
                name,
                format!("value {i} is not finite"),
            ));
        }
        Ok(out)
    }

    /// An int32 array of the given shape.
    ///
    /// # Errors
    /// Missing array, wrong shape or dtype.
    pub fn i32s(&self, name: &str, shape: &[usize]) -> Result<Vec<i32>, BodyError> {
        let v = self.view(name, shape)?;
        if v.dtype() != Dtype::I32 {
            return Err(BodyError::format(
                self.path,
                name,
                format!("dtype {:?}, expected int32", v.dtype()),
            ));
        }
        Ok(v.data()
            .chunks_exact(4)
            .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }

    /// The file path.
    pub fn path(&self) -> &Path {
        self.path
    }
}
