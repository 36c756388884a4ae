"""The site map form: every roller of a site on one map, live from the MQTT broker."""
