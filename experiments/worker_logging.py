"""Imported by the fork server that local Dask workers are forked from
(``cluster.local_cluster``), never by the process that plans the cases: a
worker parses the same model files as the planning process did, whose
one-line summary of each file (``diagrams.ros_description``) has already
been printed there. The workers keep the summaries' full text in their own
``PARSER_WARNINGS``; they print only errors of that logger."""

import logging

from coopdrake.diagrams.ros_description import PARSE_LOGGER

logging.getLogger(PARSE_LOGGER).setLevel(logging.ERROR)
