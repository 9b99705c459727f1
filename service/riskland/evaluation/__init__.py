"""The paper's landing metrics, judged by a metric camera, and the SU/SC/DU/DC trials."""
