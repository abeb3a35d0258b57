"""The building-map domain: model, validation, YAML I/O, survey, routing."""
