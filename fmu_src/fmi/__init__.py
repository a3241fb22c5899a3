"""FMI pieces shared by all models: variable records, model description, pythonfmu adapter, C plumbing."""
