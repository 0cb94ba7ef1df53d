"""From an IGWN alert to plans: ``piso alert``, ``piso listen`` and sky maps by URL or superevent id.

Modules (imported on use; nothing here loads Kafka, GraceDB or astropy):

* :mod:`piso.alerts.notice` -- decode and validate JSON/Avro/VOEvent notices, the embedded sky map
* :mod:`piso.alerts.criteria` -- the TOML configuration and the trigger criteria
* :mod:`piso.alerts.handle` -- one notice: criteria, a folder, a ``piso plan`` per telescope
* :mod:`piso.alerts.listen` -- the consumer loop over GCN Kafka (``gcn-kafka``, optional extra)
* :mod:`piso.alerts.fetch` -- sky maps by URL or GraceDB superevent id, with a download cache
"""
