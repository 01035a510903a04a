//! The results' [`Device`] as a torch device, checked against this build and machine.

use crate::AgentError;
pub use famjoco_results::Device;

/// The torch device of `d`, if this build has CUDA and torch sees device N.
pub fn tch(d: Device) -> Result<tch::Device, AgentError> {
    let Device::Cuda(n) = d else { return Ok(tch::Device::Cpu) };
    if !cfg!(famjoco_cuda) {
        return Err(AgentError::Device(format!(
            "--device {d}: this famjoco was built without CUDA (no NVIDIA driver on the build machine; rebuild with FAMJOCO_CUDA=1 to force it)"
        )));
    }
    let have = tch::Cuda::device_count() as usize;
    if n >= have {
        return Err(AgentError::Device(format!("--device {d}: torch sees {have} CUDA device(s) on this machine")));
    }
    Ok(tch::Device::Cuda(n))
}
