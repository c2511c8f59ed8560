"""Package data: templates (read through qrm_toolchain.formats.resources)."""
