"""Built-in abstraction plugins, registered under the ``cst_bayes.abstractions`` entry points."""
