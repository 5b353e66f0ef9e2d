"""Built-in segment-model plugins, registered under the ``cst_bayes.models`` entry points."""
