<!DOCTYPE PickedPoints>
<PickedPoints>

</PickedPoints>
