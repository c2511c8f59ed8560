"""Package data: the generated set of the default model (written by `qrm derive generate`)."""
