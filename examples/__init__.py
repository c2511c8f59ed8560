"""Package data: examples (read through qrm_toolchain.formats.resources)."""
