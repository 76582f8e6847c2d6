//! The tensor backend: one place that says where tensors live.
//!
//! Everything runs on the CPU. Two pure-Rust burn backends exist, `ndarray` and `flex`; the
//! default is `flex`, which `benches/body.rs` measured faster for our shapes (100 frames of the
//! fitting model: forward 19 ms vs 72 ms, forward + backward 53 ms vs 76 ms on 2 cores), and
//! `COMPLETE4D_BACKEND=flex|ndarray` overrides it for comparisons.

use burn::tensor::Device;

/// A CPU backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// burn-ndarray.
    Ndarray,
    /// burn-flex.
    Flex,
}

impl Backend {
    /// The default backend, or the one named by `COMPLETE4D_BACKEND`.
    pub fn from_env() -> Self {
        match std::env::var("COMPLETE4D_BACKEND").ok().as_deref() {
            Some("flex") => Backend::Flex,
            Some("ndarray") => Backend::Ndarray,
            None => Backend::Flex,
            Some(other) => {
                tracing::warn!(
                    "COMPLETE4D_BACKEND={other:?} is not a backend (flex, ndarray): using flex"
                );
                Backend::Flex
            }
        }
    }

    /// A device of this backend without autodiff.
    pub fn device(self) -> Device {
        match self {
            #[allow(deprecated)]
            Backend::Ndarray => Device::ndarray(),
            Backend::Flex => Device::flex(),
        }
    }
}

/// The default device without autodiff (inference, data).
pub fn device() -> Device {
    Backend::from_env().device()
}

/// The default device with autodiff (fitting, training).
pub fn autodiff_device() -> Device {
    device().autodiff()
}
