"""Embedded targets: the generated model and the runtimes cross-compiled for Cortex-M
and aarch64, run under QEMU and compared with x86-64 double (docs/embedded.md)."""
