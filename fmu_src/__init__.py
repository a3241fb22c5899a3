"""railgreen's FMUs (import name railgreen.fmus): one folder per model, the shared FMI pieces in fmi/."""
