"""A whole run: capture -> fit -> articulate -> mesh -> export -> check -> (eval) -> report.

structuregs.pipeline.run           run_pipeline: the stages chained under one OUT folder
structuregs.pipeline.stages        one function per stage (fit_stage, mesh_stage ...)
structuregs.pipeline.dependencies  the optional libraries each stage needs, checked first
structuregs.pipeline.report        progress lines and OUT/pipeline.json
structuregs.pipeline.cli           `structuregs run`, `demo`, `export`, `eval`, `view`, `config`
"""
