"""Studies built on the runtime: reproduction of the thesis tables (last pipeline stage)."""
