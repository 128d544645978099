"""The paper's eight scenes (Table I, §V), reconstructed as scene files."""
