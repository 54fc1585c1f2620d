# @package model
# no modality dropout (the paper's and the authors' MinkLoc++)
modality_dropout: null
