# A dense mixed panel: 160 holes M2-M5 in rows of size blocks; countersink gaps 3 mm and up.
panel:
  name: dense_panel
  width_mm: 209
  height_mm: 141
  thickness_mm: 6.0
  holes:
  - id: D0000
    x_mm: 12.0
    y_mm: 12.0
    size: M2
  - id: D0001
    x_mm: 20.65
    y_mm: 12.0
    size: M2
  - id: D0002
    x_mm: 29.84
    y_mm: 12.0
    size: M2
  - id: D0003
    x_mm: 40.7
    y_mm: 12.0
    size: M3.5
  - id: D0004
    x_mm: 51.9
    y_mm: 12.0
    size: M3.5
  - id: D0005
    x_mm: 63.55
    y_mm: 12.0
    size: M3.5
  - id: D0006
    x_mm: 73.45
    y_mm: 12.0
    size: M2
  - id: D0007
    x_mm: 82.59
    y_mm: 12.0
    size: M2
  - id: D0008
    x_mm: 89.99
    y_mm: 12.0
    size: M2
  - id: D0009
    x_mm: 99.3
    y_mm: 12.0
    size: M3.5
  - id: D0010
    x_mm: 112.15
    y_mm: 12.0
    size: M3.5
  - id: D0011
    x_mm: 124.94
    y_mm: 12.0
    size: M3.5
  - id: D0012
    x_mm: 134.24
    y_mm: 12.0
    size: M2
  - id: D0013
    x_mm: 142.58
    y_mm: 12.0
    size: M2
  - id: D0014
    x_mm: 150.58
    y_mm: 12.0
    size: M2
  - id: D0015
    x_mm: 160.44
    y_mm: 12.0
    size: M3.5
  - id: D0100
    x_mm: 12.0
    y_mm: 23.8
    size: M2.5
  - id: D0101
    x_mm: 21.01
    y_mm: 23.8
    size: M2.5
  - id: D0102
    x_mm: 30.4
    y_mm: 23.8
    size: M2.5
  - id: D0103
    x_mm: 40.85
    y_mm: 23.8
    size: M4
  - id: D0104
    x_mm: 54.26
    y_mm: 23.8
    size: M4
  - id: D0105
    x_mm: 67.77
    y_mm: 23.8
    size: M4
  - id: D0106
    x_mm: 80.21
    y_mm: 23.8
    size: M2.5
  - id: D0107
    x_mm: 88.71
    y_mm: 23.8
    size: M2.5
  - id: D0108
    x_mm: 98.79
    y_mm: 23.8
    size: M2.5
  - id: D0109
    x_mm: 110.49
    y_mm: 23.8
    size: M4
  - id: D0110
    x_mm: 124.86
    y_mm: 23.8
    size: M4
  - id: D0111
    x_mm: 137.26
    y_mm: 23.8
    size: M4
  - id: D0112
    x_mm: 148.15
    y_mm: 23.8
    size: M2.5
  - id: D0113
    x_mm: 156.97
    y_mm: 23.8
    size: M2.5
  - id: D0114
    x_mm: 166.69
    y_mm: 23.8
    size: M2.5
  - id: D0115
    x_mm: 177.14
    y_mm: 23.8
    size: M4
  - id: D0200
    x_mm: 12.0
    y_mm: 37.7
    size: M3
  - id: D0201
    x_mm: 21.39
    y_mm: 37.7
    size: M3
  - id: D0202
    x_mm: 30.69
    y_mm: 37.7
    size: M3
  - id: D0203
    x_mm: 42.11
    y_mm: 37.7
    size: M5
  - id: D0204
    x_mm: 56.54
    y_mm: 37.7
    size: M5
  - id: D0205
    x_mm: 70.87
    y_mm: 37.7
    size: M5
  - id: D0206
    x_mm: 82.22
    y_mm: 37.7
    size: M3
  - id: D0207
    x_mm: 93.36
    y_mm: 37.7
    size: M3
  - id: D0208
    x_mm: 103.91
    y_mm: 37.7
    size: M3
  - id: D0209
    x_mm: 116.29
    y_mm: 37.7
    size: M5
  - id: D0210
    x_mm: 129.69
    y_mm: 37.7
    size: M5
  - id: D0211
    x_mm: 144.09
    y_mm: 37.7
    size: M5
  - id: D0212
    x_mm: 155.93
    y_mm: 37.7
    size: M3
  - id: D0213
    x_mm: 165.25
    y_mm: 37.7
    size: M3
  - id: D0214
    x_mm: 174.55
    y_mm: 37.7
    size: M3
  - id: D0215
    x_mm: 186.29
    y_mm: 37.7
    size: M5
  - id: D0300
    x_mm: 12.0
    y_mm: 51.0
    size: M3.5
  - id: D0301
    x_mm: 23.2
    y_mm: 51.0
    size: M3.5
  - id: D0302
    x_mm: 35.78
    y_mm: 51.0
    size: M3.5
  - id: D0303
    x_mm: 45.49
    y_mm: 51.0
    size: M2
  - id: D0304
    x_mm: 53.62
    y_mm: 51.0
    size: M2
  - id: D0305
    x_mm: 61.02
    y_mm: 51.0
    size: M2
  - id: D0306
    x_mm: 70.33
    y_mm: 51.0
    size: M3.5
  - id: D0307
    x_mm: 83.19
    y_mm: 51.0
    size: M3.5
  - id: D0308
    x_mm: 94.7
    y_mm: 51.0
    size: M3.5
  - id: D0309
    x_mm: 104.0
    y_mm: 51.0
    size: M2
  - id: D0310
    x_mm: 111.94
    y_mm: 51.0
    size: M2
  - id: D0311
    x_mm: 121.1
    y_mm: 51.0
    size: M2
  - id: D0312
    x_mm: 131.42
    y_mm: 51.0
    size: M3.5
  - id: D0313
    x_mm: 142.62
    y_mm: 51.0
    size: M3.5
  - id: D0314
    x_mm: 155.51
    y_mm: 51.0
    size: M3.5
  - id: D0315
    x_mm: 166.09
    y_mm: 51.0
    size: M2
  - id: D0400
    x_mm: 12.0
    y_mm: 62.8
    size: M4
  - id: D0401
    x_mm: 25.88
    y_mm: 62.8
    size: M4
  - id: D0402
    x_mm: 38.47
    y_mm: 62.8
    size: M4
  - id: D0403
    x_mm: 50.0
    y_mm: 62.8
    size: M2.5
  - id: D0404
    x_mm: 58.5
    y_mm: 62.8
    size: M2.5
  - id: D0405
    x_mm: 68.01
    y_mm: 62.8
    size: M2.5
  - id: D0406
    x_mm: 80.21
    y_mm: 62.8
    size: M4
  - id: D0407
    x_mm: 93.33
    y_mm: 62.8
    size: M4
  - id: D0408
    x_mm: 105.73
    y_mm: 62.8
    size: M4
  - id: D0409
    x_mm: 117.38
    y_mm: 62.8
    size: M2.5
  - id: D0410
    x_mm: 125.99
    y_mm: 62.8
    size: M2.5
  - id: D0411
    x_mm: 135.27
    y_mm: 62.8
    size: M2.5
  - id: D0412
    x_mm: 145.72
    y_mm: 62.8
    size: M4
  - id: D0413
    x_mm: 158.77
    y_mm: 62.8
    size: M4
  - id: D0414
    x_mm: 171.47
    y_mm: 62.8
    size: M4
  - id: D0415
    x_mm: 183.55
    y_mm: 62.8
    size: M2.5
  - id: D0500
    x_mm: 12.0
    y_mm: 76.7
    size: M5
  - id: D0501
    x_mm: 26.16
    y_mm: 76.7
    size: M5
  - id: D0502
    x_mm: 41.52
    y_mm: 76.7
    size: M5
  - id: D0503
    x_mm: 52.87
    y_mm: 76.7
    size: M3
  - id: D0504
    x_mm: 63.35
    y_mm: 76.7
    size: M3
  - id: D0505
    x_mm: 73.86
    y_mm: 76.7
    size: M3
  - id: D0506
    x_mm: 86.48
    y_mm: 76.7
    size: M5
  - id: D0507
    x_mm: 99.88
    y_mm: 76.7
    size: M5
  - id: D0508
    x_mm: 114.64
    y_mm: 76.7
    size: M5
  - id: D0509
    x_mm: 126.29
    y_mm: 76.7
    size: M3
  - id: D0510
    x_mm: 136.47
    y_mm: 76.7
    size: M3
  - id: D0511
    x_mm: 145.77
    y_mm: 76.7
    size: M3
  - id: D0512
    x_mm: 157.6
    y_mm: 76.7
    size: M5
  - id: D0513
    x_mm: 171.8
    y_mm: 76.7
    size: M5
  - id: D0514
    x_mm: 185.4
    y_mm: 76.7
    size: M5
  - id: D0515
    x_mm: 196.75
    y_mm: 76.7
    size: M3
  - id: D0600
    x_mm: 12.0
    y_mm: 90.0
    size: M2
  - id: D0601
    x_mm: 21.34
    y_mm: 90.0
    size: M2
  - id: D0602
    x_mm: 28.74
    y_mm: 90.0
    size: M2
  - id: D0603
    x_mm: 38.47
    y_mm: 90.0
    size: M3.5
  - id: D0604
    x_mm: 51.01
    y_mm: 90.0
    size: M3.5
  - id: D0605
    x_mm: 62.81
    y_mm: 90.0
    size: M3.5
  - id: D0606
    x_mm: 72.11
    y_mm: 90.0
    size: M2
  - id: D0607
    x_mm: 81.26
    y_mm: 90.0
    size: M2
  - id: D0608
    x_mm: 89.98
    y_mm: 90.0
    size: M2
  - id: D0609
    x_mm: 99.55
    y_mm: 90.0
    size: M3.5
  - id: D0610
    x_mm: 110.75
    y_mm: 90.0
    size: M3.5
  - id: D0611
    x_mm: 123.64
    y_mm: 90.0
    size: M3.5
  - id: D0612
    x_mm: 134.83
    y_mm: 90.0
    size: M2
  - id: D0613
    x_mm: 144.03
    y_mm: 90.0
    size: M2
  - id: D0614
    x_mm: 151.43
    y_mm: 90.0
    size: M2
  - id: D0615
    x_mm: 161.87
    y_mm: 90.0
    size: M3.5
  - id: D0700
    x_mm: 12.0
    y_mm: 101.8
    size: M2.5
  - id: D0701
    x_mm: 20.5
    y_mm: 101.8
    size: M2.5
  - id: D0702
    x_mm: 29.29
    y_mm: 101.8
    size: M2.5
  - id: D0703
    x_mm: 40.13
    y_mm: 101.8
    size: M4
  - id: D0704
    x_mm: 54.38
    y_mm: 101.8
    size: M4
  - id: D0705
    x_mm: 66.78
    y_mm: 101.8
    size: M4
  - id: D0706
    x_mm: 78.34
    y_mm: 101.8
    size: M2.5
  - id: D0707
    x_mm: 87.2
    y_mm: 101.8
    size: M2.5
  - id: D0708
    x_mm: 97.47
    y_mm: 101.8
    size: M2.5
  - id: D0709
    x_mm: 107.92
    y_mm: 101.8
    size: M4
  - id: D0710
    x_mm: 121.6
    y_mm: 101.8
    size: M4
  - id: D0711
    x_mm: 135.14
    y_mm: 101.8
    size: M4
  - id: D0712
    x_mm: 146.34
    y_mm: 101.8
    size: M2.5
  - id: D0713
    x_mm: 154.84
    y_mm: 101.8
    size: M2.5
  - id: D0714
    x_mm: 164.16
    y_mm: 101.8
    size: M2.5
  - id: D0715
    x_mm: 175.09
    y_mm: 101.8
    size: M4
  - id: D0800
    x_mm: 12.0
    y_mm: 115.7
    size: M3
  - id: D0801
    x_mm: 21.38
    y_mm: 115.7
    size: M3
  - id: D0802
    x_mm: 32.43
    y_mm: 115.7
    size: M3
  - id: D0803
    x_mm: 44.71
    y_mm: 115.7
    size: M5
  - id: D0804
    x_mm: 58.11
    y_mm: 115.7
    size: M5
  - id: D0805
    x_mm: 72.61
    y_mm: 115.7
    size: M5
  - id: D0806
    x_mm: 84.6
    y_mm: 115.7
    size: M3
  - id: D0807
    x_mm: 95.41
    y_mm: 115.7
    size: M3
  - id: D0808
    x_mm: 104.71
    y_mm: 115.7
    size: M3
  - id: D0809
    x_mm: 116.11
    y_mm: 115.7
    size: M5
  - id: D0810
    x_mm: 130.25
    y_mm: 115.7
    size: M5
  - id: D0811
    x_mm: 143.71
    y_mm: 115.7
    size: M5
  - id: D0812
    x_mm: 155.06
    y_mm: 115.7
    size: M3
  - id: D0813
    x_mm: 164.61
    y_mm: 115.7
    size: M3
  - id: D0814
    x_mm: 175.84
    y_mm: 115.7
    size: M3
  - id: D0815
    x_mm: 188.51
    y_mm: 115.7
    size: M5
  - id: D0900
    x_mm: 12.0
    y_mm: 129.0
    size: M3.5
  - id: D0901
    x_mm: 24.06
    y_mm: 129.0
    size: M3.5
  - id: D0902
    x_mm: 36.3
    y_mm: 129.0
    size: M3.5
  - id: D0903
    x_mm: 45.6
    y_mm: 129.0
    size: M2
  - id: D0904
    x_mm: 54.75
    y_mm: 129.0
    size: M2
  - id: D0905
    x_mm: 62.84
    y_mm: 129.0
    size: M2
  - id: D0906
    x_mm: 73.32
    y_mm: 129.0
    size: M3.5
  - id: D0907
    x_mm: 84.52
    y_mm: 129.0
    size: M3.5
  - id: D0908
    x_mm: 97.09
    y_mm: 129.0
    size: M3.5
  - id: D0909
    x_mm: 107.1
    y_mm: 129.0
    size: M2
  - id: D0910
    x_mm: 115.53
    y_mm: 129.0
    size: M2
  - id: D0911
    x_mm: 122.93
    y_mm: 129.0
    size: M2
  - id: D0912
    x_mm: 133.77
    y_mm: 129.0
    size: M3.5
  - id: D0913
    x_mm: 146.78
    y_mm: 129.0
    size: M3.5
  - id: D0914
    x_mm: 158.29
    y_mm: 129.0
    size: M3.5
  - id: D0915
    x_mm: 167.59
    y_mm: 129.0
    size: M2
