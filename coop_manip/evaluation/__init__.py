"""Analysis: a log's measured figures beside the paper's predictions, the envelope's figures,
and the figures (plots)."""
