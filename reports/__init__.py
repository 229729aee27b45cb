"""Certificate documents (HTML, Markdown, JSON) rendered from a ``pac_certify.Certificate``."""
