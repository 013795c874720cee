"""The paper's metrics as pure functions of arrays, with honest circular companions."""
