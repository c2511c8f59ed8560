"""Package data: missions (read through qrm_toolchain.resources)."""
