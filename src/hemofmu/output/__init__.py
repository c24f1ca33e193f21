"""Results to files: locked reference summaries and the README tables read from them."""
