"""The paper's evaluation: tables over the test conditions and figures."""
