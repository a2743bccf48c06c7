"""PhysChoreo Studio application layer: command line, pipeline, predictor, export, benchmarks, viewer."""
