# @package model.cloud.backbone.backend
# spconv 2.x (pip install -e '.[spconv]'); on CPU it runs single-threaded, its only correct setting
_target_: minklocpp.sparse.SpconvBackend
