"""An example mjnav plugin: the `potential-field` controller."""
