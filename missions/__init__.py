"""Package data: missions (read through qrm_toolchain.formats.resources)."""
