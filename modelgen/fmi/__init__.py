"""FMI export: a generated model and the runtimes as Functional Mock-up Units (FMI 2.0 and
3.0). `modelgen.fmi.fmu.build` writes one FMU; docs/fmi.md describes the variables."""
