"""Package data: sweeps (read through qrm_toolchain.formats.resources)."""
