"""Package data: models (read through qrm_toolchain.resources)."""
