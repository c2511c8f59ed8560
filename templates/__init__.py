"""Package data: templates (read through qrm_toolchain.resources)."""
