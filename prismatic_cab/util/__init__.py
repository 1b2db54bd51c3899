"""Small shared helpers (imported by training and evaluation alike, so evaluation never imports training):
atomic file writes and full-disk refusals (``io``), CLI error handling (``cli``), where a folder lives
(``location``) and the one-writer-per-folder lock (``folder_lock``)."""
