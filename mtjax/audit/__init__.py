"""The reproduction audit: the paper's claims as data, measured against a study's runs."""
