"""Package data: models (read through qrm_toolchain.formats.resources)."""
