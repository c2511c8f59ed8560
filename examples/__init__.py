"""Package data: examples (read through qrm_toolchain.resources)."""
