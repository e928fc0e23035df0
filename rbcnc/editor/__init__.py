"""Editor tools: the language server (lsp) and the canonical layout of a program (fmt)."""
