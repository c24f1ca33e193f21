"""The model in a browser: the FMU's C compiled to WebAssembly, its JavaScript API, the page."""
